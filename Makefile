# rehab-ros: the two commands are `make demo` (run a simulated therapy session) and
# `make test` (lint, type-check and run every test). Both create the environment first.
VENV ?= .venv
PY := $(VENV)/bin/python
PYTEST_ARGS ?=

.PHONY: setup test test-all lint demo bench bench-quick colcon clean

setup:
	@bash tools/setup_env.sh

lint: setup
	@$(PY) tools/lint.py

test: setup
	@$(PY) tools/lint.py
	@$(PY) tools/run_tests.py $(PYTEST_ARGS)

# Everything, the slow protocol runs and the real-time tests included (hours, not for CI).
test-all: setup
	@$(PY) tools/lint.py
	@$(PY) tools/run_tests.py --all $(PYTEST_ARGS)

demo: setup
	@$(VENV)/bin/rehab-session elbow-follow

bench: setup
	@$(PY) bench/run.py

bench-quick: setup
	@$(PY) bench/run.py --quick

# Build the workspace the way a ROS lab does (colcon), inside the project environment.
colcon: setup
	@bash tools/colcon_build.sh build/colcon

clean:
	rm -rf build install log
