"""QoS profiles of the package's topics, and the subscription that hears latched and volatile
publishers alike.

Latched topics (``/obstacles``, ``/goal_pose`` from a latched publisher, plans) are read with
two subscriptions, one TRANSIENT_LOCAL (gets what a latched publisher sent before we started)
and one VOLATILE (the only kind a volatile publisher, such as a test or an RViz tool, can
match); a message that reaches both is handled once.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable, Mapping
from typing import Any

from rclpy.callback_groups import CallbackGroup
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)

__all__ = ["LATCHED", "LATEST", "LIVE", "POSES", "subscribe_latched_and_live"]

#: Latched: a late subscriber still gets the last message.
LATCHED = QoSProfile(
    depth=1,
    history=HistoryPolicy.KEEP_LAST,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

#: Volatile and reliable: what a default publisher offers.
LIVE = QoSProfile(
    depth=10,
    history=HistoryPolicy.KEEP_LAST,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: Volatile, reliable, and only the newest message waits: for commands where a newer one
#: replaces an older one (steering streams), so a burst never queues behind itself.
LATEST = QoSProfile(
    depth=1,
    history=HistoryPolicy.KEEP_LAST,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: Pose subscriptions: best effort hears reliable and best-effort publishers alike.
POSES = qos_profile_sensor_data


def subscribe_latched_and_live(
    node: Node,
    msg_type: Any,
    topic: str,
    callback: Callable[[Any], None],
    callback_group: CallbackGroup | None = None,
    accept_latched: Callable[[Any], bool] | None = None,
    live: QoSProfile = LIVE,
) -> list[Any]:
    """Subscribe so both latched and volatile publishers are heard, each message once.

    Args:
        live: the volatile reader's profile (:data:`LATEST` keeps only the newest message).
        accept_latched: a filter for what the latched reader delivers (which may be history
            from before we started); a refused message still gets through if the volatile
            reader hears it live.

    Returns:
        the two subscriptions (keep them alive).
    """
    seen: deque[tuple[Any, Any]] = deque(maxlen=64)
    lock = threading.Lock()  # the two readers may run on different executor threads

    def once(msg: Any, info: Mapping[str, Any]) -> None:
        # The writer's timestamp and sequence number identify one sample across both readers.
        key = (info.get("source_timestamp"), info.get("publication_sequence_number"))
        if None not in key:
            with lock:
                if key in seen:
                    return
                seen.append(key)
        callback(msg)

    def latched(msg: Any, info: Mapping[str, Any]) -> None:
        if accept_latched is None or accept_latched(msg):
            once(msg, info)

    # A volatile publisher is an incompatible match for the latched reader; that is expected
    # (the volatile reader hears it), so don't warn about it.
    quiet = SubscriptionEventCallbacks(incompatible_qos=lambda _event: None)
    return [
        node.create_subscription(msg_type, topic, latched, LATCHED,
                                 callback_group=callback_group, event_callbacks=quiet),
        node.create_subscription(msg_type, topic, once, live, callback_group=callback_group),
    ]
