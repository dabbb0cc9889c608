# The two commands of the README:
#   make run    set everything up, then run the closed-loop seed scenario (disturbed, replanned)
#   make test   set everything up, then run every test
# Both start from nothing: a Python 3.11 venv in .venv, the package built by colcon in install/.

PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
OUT ?= out

# DDS discovery must stay on this machine; every run gets its own domain.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_DOMAIN_ID ?= $(shell echo $$(( $$$$ % 200 + 1 )))
unexport ROS_LOCALHOST_ONLY

SOURCES := $(shell find collocation_planner -name "*.py") $(wildcard config/*.yaml rviz/*.rviz) \
	setup.py setup.cfg package.xml bin/planner_node
MSGS_SOURCES := $(wildcard collocation_planner_msgs/msg/*.msg collocation_planner_msgs/action/*.action) \
	collocation_planner_msgs/CMakeLists.txt collocation_planner_msgs/package.xml

# The ROS wheels install their share/ (ament index, CMake configs) into the venv itself.
# colcon builds collocation_planner_msgs against it, with the venv's python first on PATH.
BUILD_ENV := env AMENT_PREFIX_PATH=$(CURDIR)/$(VENV) PATH=$(CURDIR)/$(BIN):$$PATH

# What sourcing install/setup.bash would add for collocation_planner_msgs: its generated
# libraries have no RPATH (LD_LIBRARY_PATH), its Python package (PYTHONPATH), the ament index
# (AMENT_PREFIX_PATH, the venv's too). Every python that may import the messages runs under
# it: the loader reads LD_LIBRARY_PATH once at start-up, so it must be set before the process
# starts (the wheels' start-up re-exec, ros-wheels-bootstrapper, keeps what is there).
PY_SITE := lib/python$(shell $(PYTHON) -c 'import sys; print("%d.%d" % sys.version_info[:2])')/site-packages
MSGS_PREFIX := $(CURDIR)/install/collocation_planner_msgs
ROS_ENV := env \
	AMENT_PREFIX_PATH=$(MSGS_PREFIX):$(CURDIR)/install/collocation_planner:$(CURDIR)/$(VENV)$${AMENT_PREFIX_PATH:+:$$AMENT_PREFIX_PATH} \
	LD_LIBRARY_PATH=$(MSGS_PREFIX)/lib$${LD_LIBRARY_PATH:+:$$LD_LIBRARY_PATH} \
	PYTHONPATH=$(MSGS_PREFIX)/$(PY_SITE)$${PYTHONPATH:+:$$PYTHONPATH}

.PHONY: all setup build run solve test lint bench docs clean

all: run

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(VENV)/.installed: requirements.txt scripts/repair_ros_wheels.py | $(BIN)/python
	$(BIN)/pip install --disable-pip-version-check -q -r requirements.txt 2>&1 | grep -v "is ignored" || true
	$(BIN)/python -c "import rclpy, casadi, scipy, matplotlib"
	$(BIN)/python scripts/repair_ros_wheels.py
	touch $@

setup: $(VENV)/.installed

# The repository root is the package collocation_planner, and colcon looks no deeper than a
# package: the nested interface package is named as a base path of its own. Both build into
# the top-level build/ and install/ (package.xml's depend orders the msgs first).
install/.built: $(VENV)/.installed $(SOURCES) $(MSGS_SOURCES)
	$(BUILD_ENV) $(BIN)/colcon --log-base log build --base-paths . collocation_planner_msgs \
		--build-base build --install-base install --event-handlers console_direct- >/dev/null
	test -x install/collocation_planner/lib/collocation_planner/planner_node
	$(ROS_ENV) $(BIN)/python -c "from collocation_planner_msgs.action import PlanPaths"
	touch $@

build: install/.built

# The main job: the seed scenario in a disturbed world with a moving obstacle and a mixed
# fleet, replanned every second in closed loop (make run SCENARIO=config/seed_scenario.yaml:
# the undisturbed seed scenario, planned once, replayed and checked against its plan).
SCENARIO ?= config/disturbed_scenario.yaml
run: build
	mkdir -p $(OUT)
	$(ROS_ENV) $(BIN)/python scripts/closed_loop.py $(SCENARIO) --output $(OUT)

# The offline planner alone.
solve: setup
	mkdir -p $(OUT)
	$(ROS_ENV) $(BIN)/python -m collocation_planner solve config/seed_scenario.yaml \
		--output $(OUT)/seed_result.json --plot $(OUT)/seed.png

test: build
	$(BIN)/ruff check collocation_planner test scripts
	$(ROS_ENV) $(BIN)/python -m pytest test -q -p no:cacheprovider $(PYTEST_ARGS)

lint: setup
	$(BIN)/ruff check collocation_planner test scripts

# Every figure and table under docs/ that the README shows, made again by the code it
# describes (so that none outlives it).
docs: setup
	$(BIN)/python -m collocation_planner parameters > docs/parameters.md
	$(BIN)/python -m collocation_planner solve config/seed_scenario.yaml \
		--output $(OUT)/seed_result.json --plot docs/seed_plan.png
	$(BIN)/python -m collocation_planner solve config/near_goal_scenario.yaml \
		--output $(OUT)/near_goal_result.json --plot docs/near_goal_plan.png
	$(BIN)/python -m collocation_planner study nodes config/seed_scenario.yaml --output $(OUT)/study
	$(BIN)/python -m collocation_planner study weights config/seed_scenario.yaml --output $(OUT)/study
	$(BIN)/python -m collocation_planner study methods config/seed_scenario.yaml --output $(OUT)/study
	cp $(OUT)/study/study_nodes.png $(OUT)/study/study_weights.png $(OUT)/study/study_methods.png docs/

bench: setup
	$(ROS_ENV) $(BIN)/python -m collocation_planner bench --output $(OUT)/bench.json

clean:
	rm -rf build install log $(OUT)
