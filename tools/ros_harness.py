"""Helpers for tests and scripts that run the nodes as real processes and talk to them.

It lives in the source checkout, not in the installed package: it falls back on this
checkout's ``install/``. ``test/conftest.py`` and ``scripts/closed_loop.py`` put this folder
on ``sys.path`` (``import ros_harness``).

* :func:`ros_environment` pins DDS discovery to this machine: ``ROS_AUTOMATIC_DISCOVERY_RANGE
  =LOCALHOST``, an explicit ``ROS_DOMAIN_ID``, no ``ROS_LOCALHOST_ONLY``. The test process
  itself must run with the same values before it calls ``rclpy.init`` (:func:`pin_discovery`).
* :func:`node_command` resolves an executable as ``ros2 run`` does: through ``ros2 run`` where
  the CLI exists, otherwise ``<prefix>/lib/collocation_planner/<exe>`` of the first prefix in
  ``AMENT_PREFIX_PATH`` (then this checkout's ``install/``) whose ament index lists the package.
* :class:`NodeProcess` starts one node with its own log files and stops it with SIGINT.
* :class:`TestNode` is the rclpy node a test talks through: latched/volatile subscriptions
  that collect messages, service calls with timeouts, and waiting on conditions while
  spinning.
* :class:`NodeGroup` is a planner (and a simulator) on one private domain with a test node:
  what every end-to-end test module starts once (:func:`module_group`).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

PACKAGE = "collocation_planner"
#: The source checkout this module lives in (its install/ is the fallback prefix).
REPO = Path(__file__).resolve().parents[1]
DEFAULT_PREFIX = REPO / "install" / PACKAGE
_MARKER = Path("share") / "ament_index" / "resource_index" / "packages" / PACKAGE


def domain_id(salt: int = 0) -> int:
    """A ROS domain id in 1..200 from the process id (and ``salt``), unique per run."""
    return (os.getpid() + salt) % 200 + 1


def package_prefix() -> Path:
    """The install prefix of the package, found through its ament index marker.

    Raises:
        FileNotFoundError: no prefix has it (run ``make build``).
    """
    candidates = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    candidates.append(DEFAULT_PREFIX)
    for prefix in candidates:
        if (prefix / _MARKER).is_file():
            return prefix
    raise FileNotFoundError(
        f"package {PACKAGE} not found in AMENT_PREFIX_PATH or {DEFAULT_PREFIX}; run `make build`"
    )


def config_file(name: str) -> Path:
    """An installed scenario file, ``share/collocation_planner/config/<name>``."""
    return package_prefix() / "share" / PACKAGE / "config" / name


def ros_environment(domain: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment a node process gets: discovery pinned, the install prefixes "sourced".

    Both prefixes, the package's and its interfaces' (``collocation_planner_msgs``, beside it
    in colcon's isolated install, or the same prefix in a merged one): the generated message
    libraries have no RPATH, so ``LD_LIBRARY_PATH`` must name their ``lib/`` when the process
    starts. The test process itself needs the same before it starts (``make test`` does it).
    """
    env = dict(os.environ if base is None else base)
    env.pop("ROS_LOCALHOST_ONLY", None)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(domain)
    prefix = package_prefix()
    msgs = prefix.parent / "collocation_planner_msgs"
    if (prefix / "share" / "collocation_planner_msgs").is_dir():
        msgs = prefix
    # What sourcing the prefixes' local_setup would add.
    site = Path("lib") / f"python{sys.version_info.major}.{sys.version_info.minor}"
    site = site / "site-packages"
    for variable, values in (
        ("AMENT_PREFIX_PATH", [prefix, msgs]),
        ("PYTHONPATH", [prefix / site, msgs / site]),
        ("LD_LIBRARY_PATH", [msgs / "lib"]),
    ):
        ours = list(dict.fromkeys(str(value) for value in values))
        parts = [p for p in env.get(variable, "").split(os.pathsep) if p and p not in ours]
        env[variable] = os.pathsep.join([*ours, *parts])
    env["PYTHONUNBUFFERED"] = "1"
    env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    return env


def pin_discovery(domain: int) -> None:
    """Set this process's discovery variables (before ``rclpy.init``)."""
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ["ROS_DOMAIN_ID"] = str(domain)


def node_command(executable: str) -> list[str]:
    """The command ``ros2 run collocation_planner <executable>`` stands for."""
    if shutil.which("ros2"):
        return ["ros2", "run", PACKAGE, executable]
    path = package_prefix() / "lib" / PACKAGE / executable
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f"{path} is not an executable; run `make build`")
    return [str(path)]


class NodeProcess:
    """One node as its own process, its output in ``log_dir/<name>.log``.

    Args:
        executable: ``planner_node`` or ``simulator_node``.
        params_file: the scenario file (``--ros-args --params-file``).
        domain: ROS domain id.
        log_dir: where the log goes.
        parameters: extra ``-p name:=value`` overrides.
        namespace: the node's namespace (``-r __ns:=...``), '' for the default.
        log_name: the log file's stem (default ``executable``).
        env: the environment (default :func:`ros_environment` of ``domain``).
        prefix: a command the node command is run under (e.g. ``ip netns exec NAME``).
    """

    def __init__(
        self,
        executable: str,
        params_file: Path | str,
        domain: int,
        log_dir: Path,
        parameters: Mapping[str, Any] | None = None,
        namespace: str = "",
        log_name: str | None = None,
        env: Mapping[str, str] | None = None,
        prefix: Sequence[str] = (),
    ) -> None:
        self.executable = executable
        self.log_path = Path(log_dir) / f"{log_name or executable}.log"
        command = [*prefix, *node_command(executable), "--ros-args",
                   "--params-file", str(params_file)]
        if namespace:
            command += ["-r", f"__ns:={namespace}"]
        for name, value in (parameters or {}).items():
            command += ["-p", f"{name}:={value}"]
        self.command = command
        self._log = open(self.log_path, "w", encoding="utf-8")  # noqa: SIM115 - closed in stop
        self.process = subprocess.Popen(
            command, env=dict(env) if env is not None else ros_environment(domain),
            stdout=self._log, stderr=subprocess.STDOUT, cwd=log_dir, start_new_session=True,
        )

    @property
    def pid(self) -> int:
        return self.process.pid

    def alive(self) -> bool:
        return self.process.poll() is None

    def log(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(encoding="utf-8", errors="replace")

    def interrupt(self, timeout: float = 15.0) -> int:
        """SIGINT, as Ctrl-C would send; wait for the exit code (SIGKILL after ``timeout``)."""
        if self.alive():
            # The process itself (it re-execs in place to set LD_LIBRARY_PATH, same pid).
            self.process.send_signal(signal.SIGINT)
        try:
            code = self.process.wait(timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            code = self.process.wait(5.0)
            code = -9 if code is None else code
        self._log.close()
        return code

    def stop(self) -> int:
        """Stop if still running (for cleanup); the exit code."""
        if self.alive():
            return self.interrupt()
        if not self._log.closed:
            self._log.close()
        return self.process.returncode


def descendant_pids(pid: int) -> list[int]:
    """Every process below ``pid`` (a planner node's solver process, for one)."""
    found = []
    for task in Path(f"/proc/{pid}/task").glob("*/children"):
        try:
            children = [int(c) for c in task.read_text().split()]
        except (FileNotFoundError, ProcessLookupError):
            continue
        for child in children:
            found += [child, *descendant_pids(child)]
    return found


def solver_pids(process: NodeProcess) -> list[int]:
    """The pids of a planner node's solver processes (none before one started)."""
    found = []
    for pid in descendant_pids(process.pid):
        try:
            if "collocation_planner.solve.solver_process" in Path(
                    f"/proc/{pid}/cmdline").read_text(errors="replace"):
                found.append(pid)
        except (FileNotFoundError, ProcessLookupError):
            continue
    return found


def wait_until(
    condition: Callable[[], Any], timeout: float, spin: Callable[[float], None] | None = None,
    what: str = "condition",
) -> Any:
    """Poll ``condition`` (spinning ``spin(dt)`` in between) until truthy; return its value.

    Raises:
        TimeoutError: naming ``what``.
    """
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout} s waiting for {what}")
        if spin is not None:
            spin(0.05)
        else:
            time.sleep(0.05)


def traceback_in(text: str) -> bool:
    return "Traceback (most recent call last)" in text


class TestNode:
    """The test's own rclpy node (another node on the graph, as a user's would be).

    It runs its executor on a background thread, so collected messages keep arriving while a
    test blocks on a service call.
    """

    __test__ = False  # not a pytest class

    def __init__(self, name: str = "e2e_test") -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._lock = threading.Lock()
        self.messages: dict[str, list[Any]] = {}
        self._clients: dict[str, Any] = {}
        self._spinner = threading.Thread(target=self._spin, daemon=True)
        self._spinner.start()

    def _spin(self) -> None:
        while self._rclpy.ok(context=self.context):
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # shutting down
                if not self._rclpy.ok(context=self.context):
                    return
                raise

    def collect(self, msg_type: Any, topic: str, latched: bool = False) -> list[Any]:
        """Keep every message of ``topic``; returns the (growing) list. A topic collected
        already keeps its one subscription (no message is kept twice)."""
        from rclpy.qos import DurabilityPolicy, QoSProfile

        qos = QoSProfile(depth=50)
        if latched:
            qos = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        key = topic
        with self._lock:
            if key in self.messages:
                return self.messages[key]
            self.messages[key] = []

        def keep(msg: Any) -> None:
            with self._lock:
                self.messages[key].append(msg)

        self.node.create_subscription(msg_type, topic, keep, qos)
        return self.messages[key]

    def received(self, topic: str) -> list[Any]:
        with self._lock:
            return list(self.messages.get(topic, []))

    def clear(self, topic: str) -> None:
        """Forget the messages of a collected ``topic`` so far (the list collect returned)."""
        with self._lock:
            if topic in self.messages:
                self.messages[topic].clear()

    def publisher(self, msg_type: Any, topic: str, latched: bool = False) -> Any:
        from rclpy.qos import DurabilityPolicy, QoSProfile

        qos = QoSProfile(depth=10)
        if latched:
            qos = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        return self.node.create_publisher(msg_type, topic, qos)

    def wait_for_service(self, name: str, timeout: float) -> Any:
        from std_srvs.srv import Trigger

        client = self.node.create_client(Trigger, name)
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f"service {name} did not appear within {timeout} s")
        return client

    def call_async(self, srv_type: Any, name: str, request: Any,
                   timeout: float) -> Callable[[float], Any]:
        """Start a call of service ``name`` (waiting up to ``timeout`` [s] for it to appear);
        returns ``wait(seconds) -> response``."""
        client = self.node.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f"service {name} did not appear within {timeout} s")
        future = client.call_async(request)
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())

        def wait(seconds: float) -> Any:
            if not done.wait(seconds):
                raise TimeoutError(f"service {name} did not answer within {seconds} s")
            return future.result()

        return wait

    def call(self, srv_type: Any, name: str, request: Any, timeout: float = 10.0) -> Any:
        """Call service ``name``; its response."""
        return self.call_async(srv_type, name, request, timeout)(timeout)

    def call_trigger(self, name: str, timeout: float) -> tuple[bool, dict[str, Any]]:
        """Call a std_srvs/Trigger service; (success, message parsed as JSON if it is)."""
        return self.call_trigger_async(name, timeout)(timeout)

    def call_trigger_async(self, name: str, timeout: float) -> Callable[[float], Any]:
        """Start a Trigger call; returns ``wait(timeout) -> (success, message)``."""
        from std_srvs.srv import Trigger

        wait = self.call_async(Trigger, name, Trigger.Request(), timeout)

        def answer(seconds: float) -> tuple[bool, dict[str, Any]]:
            response = wait(seconds)
            try:
                message = json.loads(response.message)
            except ValueError:
                message = {"message": response.message}
            return response.success, message

        return answer

    def send_goal(self, action_type: Any, name: str, goal: Any, timeout: float) -> GoalCall:
        """Send an action goal (waiting up to ``timeout`` [s] for the server); the call."""
        from rclpy.action import ActionClient

        key = f"action:{name}"
        client = self._clients.get(key)
        if client is None:
            client = self._clients[key] = ActionClient(self.node, action_type, name)
        if not client.wait_for_server(timeout_sec=timeout):
            raise TimeoutError(f"action server {name} did not appear within {timeout} s")
        call = GoalCall(name, self.executor)
        # On the executor's thread: rclpy's ActionClient registers a request only after
        # sending it, so an answer that comes back first to another thread is lost.
        self.executor.create_task(
            lambda: call.sent(client.send_goal_async(goal, feedback_callback=call.on_feedback)))
        return call

    def close(self) -> None:
        self._rclpy.try_shutdown(context=self.context)
        self._spinner.join(5.0)
        try:
            self.node.destroy_node()
        except Exception:  # already gone with the context
            pass


class GoalCall:
    """One action goal sent by :meth:`TestNode.send_goal`: its feedback as it comes (with
    arrival times), its acceptance, cancel, and result."""

    def __init__(self, name: str, executor: Any) -> None:
        self.name = name
        self.feedback: list[tuple[float, Any]] = []
        self._executor = executor
        self._handle: Any = None
        self._result: Any = None
        self._accepted_event = threading.Event()
        #: Wall time [s since the epoch] the goal went out, after the server was found
        #: (None before), and the result arrived (None before): the clock the nodes' log
        #: lines are stamped with.
        self.sent_at: float | None = None
        self.ended_at: float | None = None

    def on_feedback(self, message: Any) -> None:
        self.feedback.append((time.monotonic(), message.feedback))

    def sent(self, future: Any) -> None:
        """Runs on the executor thread, as the callback below does."""
        self.sent_at = time.time()
        future.add_done_callback(self._answered)

    def _answered(self, future: Any) -> None:
        handle = future.result()
        if handle.accepted:
            self._result = handle.get_result_async()
            self._result.add_done_callback(self._ended)
        self._handle = handle
        self._accepted_event.set()

    def _ended(self, future: Any) -> None:
        self.ended_at = time.time()

    def _accepted(self) -> Any:
        """The goal handle once the server answered the goal, else None."""
        return self._handle if self._accepted_event.is_set() else None

    @property
    def done(self) -> bool:
        """The goal has ended (or was refused)."""
        handle = self._accepted()
        return handle is not None and (not handle.accepted or self._result.done())

    def result(self, timeout: float) -> tuple[int, Any]:
        """``(GoalStatus code, result)`` once the goal has ended."""
        wait_until(lambda: self.done, timeout, what=f"{self.name}: the goal's result")
        if not self._handle.accepted:
            raise AssertionError(f"{self.name}: the goal was rejected")
        answer = self._result.result()
        return answer.status, answer.result

    def status_again(self, timeout: float = 10.0) -> int:
        """Ask the server for this goal's result once more; the GoalStatus code it answers
        (STATUS_UNKNOWN once the server has let the result expire)."""
        handle = wait_until(self._accepted, timeout, what=f"{self.name}: goal accepted")
        answers: list[Any] = []
        # On the executor's thread, as send_goal (rclpy registers a request after sending it).
        self._executor.create_task(
            lambda: handle.get_result_async().add_done_callback(answers.append))
        future = wait_until(lambda: answers[0] if answers else None, timeout,
                            what=f"{self.name}: the result asked again")
        return future.result().status

    def cancel(self, timeout: float = 10.0) -> None:
        """Ask the server to cancel this goal (after it was accepted)."""
        handle = wait_until(self._accepted, timeout, what=f"{self.name}: goal accepted")
        self._executor.create_task(handle.cancel_goal_async)


class ProcessGroup:
    """Node processes and the test node that talks to them: what every group of nodes a test
    starts has (``processes``, ``test``), checked and stopped together."""

    processes: list[NodeProcess]
    test: TestNode | None

    def alive(self) -> None:
        """Every process still runs."""
        for process in self.processes:
            assert process.alive(), process.log()

    def close(self) -> None:
        if self.test is not None:
            self.test.close()
        for process in self.processes:
            process.stop()


class NodeGroup(ProcessGroup):
    """A planner process, a simulator process (unless ``with_simulator`` is false) and a test
    node, on the private domain of ``salt``, all from one scenario file (default the seed's).

    Subclasses subscribe and wait in :meth:`connect`; if it (or anything in the set-up)
    fails, every process started is stopped before the error goes on.

    Args:
        tmp: where the node logs go.
        salt: picks the ROS domain (:func:`domain_id`); one per test module.
        test_name: the test node's name.
        params_file: the scenario file.
        planner, simulator: parameter overrides of each node.
    """

    def __init__(self, tmp: Path, salt: int, test_name: str, params_file: Path | None = None,
                 planner: Mapping[str, Any] | None = None,
                 simulator: Mapping[str, Any] | None = None, with_simulator: bool = True,
                 ) -> None:
        from collocation_planner.problem.scenario import load_scenario

        self.tmp = tmp
        self.domain = domain_id(salt=salt)
        pin_discovery(self.domain)
        self.params_file = params_file or config_file("seed_scenario.yaml")
        self.scenario = load_scenario(self.params_file)
        self.names = list(self.scenario.vehicle_names)
        self.processes: list[NodeProcess] = []
        self.simulator: NodeProcess | None = None
        self.test: TestNode | None = None
        try:
            if with_simulator:
                self.simulator = NodeProcess("simulator_node", self.params_file, self.domain,
                                             tmp, simulator)
                self.processes.append(self.simulator)
            self.planner = NodeProcess("planner_node", self.params_file, self.domain, tmp,
                                       planner)
            self.processes.append(self.planner)
            self.test = TestNode(test_name)
            self.connect()
        except BaseException:
            self.close()
            raise

    def connect(self) -> None:
        """Subscribe to what the tests read and wait for the nodes: here, for planner and
        simulator to see each other (nothing without a simulator)."""
        if self.simulator is not None:
            wait_until_connected(self.test, self.names)


def module_group(group: NodeGroup) -> Iterator[NodeGroup]:
    """Body of a module-scoped fixture: yields ``group``, closes it afterwards."""
    try:
        yield group
    finally:
        group.close()


def wait_until_connected(
    test_node: TestNode, vehicles: Sequence[str], timeout: float = 30.0, settle: float = 0.5,
    namespace: str = "",
) -> None:
    """Wait until the graph shows planner and simulator (in ``namespace``, e.g.
    ``"/fleet_a"``) on each other's topics.

    The test node's discovery view stands in for theirs (all on one machine, they discover
    each other at about the same time); ``settle`` [s] gives their own matching a moment.
    Then the planner's own word is waited for: its ``/diagnostics`` poses status names an
    age for every vehicle, so a plan asked next starts from the heard poses, not the
    scenario file's starts (a loaded machine can take longer than ``settle`` to deliver one).
    """
    from diagnostic_msgs.msg import DiagnosticArray

    from collocation_planner.ros.diagnostics import NO_VALUE, pose_age_key, pose_status_name

    node = test_node.node
    test_node.collect(DiagnosticArray, "/diagnostics")

    def endpoints(kind: str, topic: str) -> set[str]:
        infos = (node.get_publishers_info_by_topic(topic) if kind == "pub"
                 else node.get_subscriptions_info_by_topic(topic))
        return {info.node_name for info in infos}

    def connected() -> bool:
        return all(
            "vehicle_simulator" in endpoints("pub", f"{namespace}/{v}/pose")
            and "collocation_planner" in endpoints("sub", f"{namespace}/{v}/pose")
            and "collocation_planner" in endpoints("pub", f"{namespace}/{v}/steering")
            and "vehicle_simulator" in endpoints("sub", f"{namespace}/{v}/steering")
            for v in vehicles
        )

    wait_until(connected, timeout, what="planner and simulator on each other's topics")
    time.sleep(settle)
    status_name = pose_status_name(f"{namespace}/collocation_planner")

    def poses_heard() -> bool:
        status = latest_status(test_node, status_name)
        ages = {kv.key: kv.value for kv in status.values} if status is not None else {}
        return all(ages.get(pose_age_key(v), NO_VALUE) != NO_VALUE for v in vehicles)

    wait_until(poses_heard, timeout, what=f"{status_name} with a pose of every vehicle")


def latest_status(test_node: TestNode, name: str, since: float = -math.inf) -> Any | None:
    """The latest ``/diagnostics`` status called ``name`` that ``test_node`` collected,
    published at or after ``since`` [s, ROS clock], or None."""
    for array in reversed(test_node.received("/diagnostics")):
        if array.header.stamp.sec + array.header.stamp.nanosec * 1e-9 < since:
            continue
        for status in array.status:
            if status.name == name:
                return status
    return None


def wait_for_report(
    test_node: TestNode, vehicles: Sequence[str], stamp: float, timeout: float,
    topic: str = "/vehicle_simulator/report", or_later: bool = False, planned: bool = False,
) -> dict[str, Any]:
    """The first simulator report where every vehicle finished the replay of plan ``stamp``
    (or, with ``or_later``, of a replan published after it) and none is replaying; with
    ``planned``, where every such replay is compared with its plan too (a plan that reached
    the simulator after its replay ended comes in a later report)."""

    def matches(command_stamp: float) -> bool:
        return command_stamp > stamp - 1e-6 if or_later else abs(command_stamp - stamp) < 1e-6

    def complete() -> dict[str, Any] | None:
        for message in reversed(test_node.received(topic)):
            report = json.loads(message.data)
            entries = report.get("vehicles", {})
            if not report.get("replaying") and all(
                name in entries and matches(entries[name]["command_stamp"])
                and (entries[name]["plan_matched"] or not planned)
                for name in vehicles
            ):
                return report
        return None

    return wait_until(complete, timeout, what=f"a report of plan {stamp} for {list(vehicles)}")


def publish_until(
    publisher: Any, msg: Any, arrived: Callable[[float], Any], timeout: float = 15.0,
    resend: float = 2.0,
) -> Any:
    """Publish ``msg`` every ``resend`` [s] until ``arrived(seconds)`` returns (it raises
    TimeoutError while ``msg`` has had no effect), for at most ``timeout`` [s]; its value.

    A volatile writer matches a reader before the reader matches it back, and a sample sent
    in that gap is dropped (matching took seconds on a loaded CI machine). Re-sending (the
    world topics are idempotent) until the effect shows removes the race instead of sleeping
    past it.
    """
    deadline = time.monotonic() + timeout
    while True:
        publisher.publish(msg)
        try:
            return arrived(min(resend, max(deadline - time.monotonic(), 0.0)))
        except TimeoutError:
            if time.monotonic() >= deadline:
                raise


def publish_until_logged(
    publisher: Any, msg: Any, processes: Sequence[NodeProcess], needle: str,
    timeout: float = 15.0, resend: float = 2.0,
) -> None:
    """Publish ``msg`` (:func:`publish_until`) until every process has logged ``needle``
    once more than before."""
    before = [process.log().count(needle) for process in processes]

    def heard() -> bool:
        return all(p.log().count(needle) > n for p, n in zip(processes, before))

    publish_until(publisher, msg, lambda seconds: wait_until(
        heard, seconds, what=f"'{needle}' in the logs"), timeout, resend)


def set_parameter(test: TestNode, node: str, name: str, value: Any) -> Any:
    """``ros2 param set``: the SetParametersResult of one parameter."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    return test.call(SetParameters, f"/{node}/set_parameters", request).results[0]


def get_parameter(test: TestNode, node: str, name: str) -> Any:
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python

    response = test.call(GetParameters, f"/{node}/get_parameters",
                         GetParameters.Request(names=[name]))
    return parameter_value_to_python(response.values[0])


#: The simulator's service that puts every vehicle back at its start.
RESET_SERVICE = "/vehicle_simulator/reset"


def reset_simulator(test: TestNode, names: Sequence[str], starts: Sequence[Any],
                    settle: float = 0.3, namespace: str = "") -> None:
    """Call the simulator's reset (in ``namespace``) and wait until every ``/<name>/pose``
    is back at its start; then ``settle`` [s] more, so that the planner has heard the same
    poses."""
    success, _ = test.call_trigger(namespace + RESET_SERVICE, 10.0)
    assert success
    for name, start in zip(names, starts):
        topic = f"{namespace}/{name}/pose"
        test.clear(topic)
        wait_until(
            lambda topic=topic, start=start: any(
                math.hypot(m.pose.position.x - start.x, m.pose.position.y - start.y) < 1e-9
                for m in test.received(topic)
            ),
            10.0, what=f"{topic} back at the start",
        )
    time.sleep(settle)
