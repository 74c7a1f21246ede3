# ros2_tire_ride: every target sets up its venv from nothing when needed (scripts/setup_env.sh).
# DDS stays on loopback in everything started from here; each run picks its own ROS_DOMAIN_ID.
#
#   make demo | test | bench | report                 ROS 2 Kilted (.venv)
#   make demo | test ROS_DISTRO=jazzy                  ROS 2 Jazzy  (.venv-jazzy)
ROS_DISTRO ?= kilted
ifeq ($(ROS_DISTRO),kilted)
VENV := .venv
else
VENV := .venv-$(ROS_DISTRO)
endif
export ROS_DISTRO
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export MPLBACKEND := Agg
PYTEST ?= -q -p no:cacheprovider

.PHONY: demo test test-ros slow setup report bench figures colcon clean

demo: setup            ## the node demo: 4 nodes over DDS in lockstep, 60 s simulated, measured vs predicted, estimated vs true
	$(VENV)/bin/tire-ride demo --params config/ride.yaml

test: setup            ## lint, then the whole test suite
	$(VENV)/bin/ruff check ros2_tire_ride test bench launch
	$(VENV)/bin/python -m pytest $(PYTEST) test

test-ros: setup        ## the node, bag, CLI and CDR tests only (what CI runs under Jazzy)
	$(VENV)/bin/python -m pytest $(PYTEST) test/nodes test/bag test/cli test/test_cdr.py test/test_packaging.py

slow: setup            ## the slow machine: the live tests 3 times on one core beside a busy loop (~10 min each)
	VENV=$(VENV) bash scripts/slow_machine.sh

setup:
	@ROS_DISTRO=$(ROS_DISTRO) VENV=$(VENV) bash scripts/setup_env.sh

report: setup          ## every thesis table beside this package's values
	$(VENV)/bin/tire-ride report

bench: setup           ## every benchmark (ratios against baselines of the same run; several minutes)
	$(VENV)/bin/python -m bench.bench_integrator
	$(VENV)/bin/python -m bench.bench_solvers
	$(VENV)/bin/python -m bench.bench_roughness
	$(VENV)/bin/python -m bench.bench_observer
	$(VENV)/bin/python -m bench.bench_observer_node
	$(VENV)/bin/python -m bench.bench_pipeline --sim
	$(VENV)/bin/python -m bench.bench_pipeline
	$(VENV)/bin/python -m bench.bench_bag

figures: setup         ## the README's figures, from the data the tests check (docs/figures/README.md)
	bash docs/figures/make_figures.sh $(VENV)

colcon:                ## build both packages with colcon into a temporary workspace, run the installed suite
	bash scripts/colcon_check.sh

clean:
	rm -rf .venv .venv-jazzy .venv-colcon-* build
