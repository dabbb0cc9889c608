# The two commands of the README:
#   make run    set everything up, then run the closed-loop seed scenario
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

SOURCES := $(wildcard collocation_planner/*.py config/*.yaml) setup.py setup.cfg package.xml

.PHONY: all setup build run solve test lint bench clean

all: run

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(VENV)/.installed: requirements.txt | $(BIN)/python
	$(BIN)/pip install --disable-pip-version-check -q -r requirements.txt 2>&1 | grep -v "is ignored" || true
	$(BIN)/python -c "import rclpy, casadi, scipy, matplotlib"
	touch $@

setup: $(VENV)/.installed

install/.built: $(VENV)/.installed $(SOURCES)
	$(BIN)/colcon --log-base log build --base-paths . --build-base build --install-base install \
		--event-handlers console_direct- >/dev/null
	test -x install/collocation_planner/lib/collocation_planner/planner_node
	touch $@

build: install/.built

# The main job: the seed scenario planned, replayed and checked in closed loop.
run: build
	mkdir -p $(OUT)
	$(BIN)/python scripts/closed_loop.py config/seed_scenario.yaml --output $(OUT)

# The offline planner alone.
solve: setup
	mkdir -p $(OUT)
	$(BIN)/python -m collocation_planner solve config/seed_scenario.yaml \
		--output $(OUT)/seed_result.json --plot $(OUT)/seed.png

test: build
	$(BIN)/ruff check collocation_planner test scripts
	$(BIN)/python -m pytest test -q -p no:cacheprovider

lint: setup
	$(BIN)/ruff check collocation_planner test scripts

bench: setup
	$(BIN)/python -m collocation_planner bench --output $(OUT)/bench.json

clean:
	rm -rf build install log $(OUT)
