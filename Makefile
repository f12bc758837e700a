# avr: the two commands a user needs are `make demo` and `make test`; both bootstrap.
SHELL := /bin/bash
VENV_PY := .venv/bin/python
# DDS stays on this machine unless the caller asks otherwise.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export ROS_DOMAIN_ID ?= 42
export MPLBACKEND ?= Agg

.PHONY: bootstrap demo test lint typecheck pytest bench bench-quick clean

bootstrap:
	@bash tools/bootstrap.sh

## make demo: the planner on the default scenario (cups), through the ament index like `ros2 run`, in the robot
## layout (the stand-in robot behind the viewpoint_driver: JointTrajectory / JointState / Image / CameraInfo on the
## graph); ARGS="--layout simulator" for the direct simulator.
demo: bootstrap
	@$(VENV_PY) tools/ros2_run.py avr_nodes planner --layout robot $(ARGS)

## make test: lint, type check, then the whole test suite.
test: bootstrap lint typecheck pytest

lint:
	@.venv/bin/ruff check .

typecheck:
	@.venv/bin/mypy

## The suite runs in two processes (pytest-xdist; each worker in a band of ROS domains of its own,
## tests/conftest.py); the Ray tests share one worker (xdist_group "ray"). PYTEST_ARGS="-p no:xdist": one process.
PYTEST_ARGS ?= -n 2 --dist loadgroup
pytest:
	@$(VENV_PY) -m pytest $(PYTEST_ARGS)

## make bench: every benchmark script; writes bench.json. A failed script makes it fail, naming the script.
bench: bootstrap
	@$(VENV_PY) tools/bench.py

## make bench-quick: every benchmark script in its quick mode (smallest sizes, every figure; the CI smoke);
## writes bench-quick.json.
bench-quick: bootstrap
	@$(VENV_PY) tools/bench.py --quick

clean:
	rm -rf ros2_ws/build ros2_ws/install ros2_ws/log
