# ros2_tire_ride: every target sets up .venv from nothing when needed (scripts/setup_env.sh).
# DDS stays on loopback in everything started from here; each run picks its own ROS_DOMAIN_ID.
VENV := .venv
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export MPLBACKEND := Agg

.PHONY: demo test setup report bench figures clean

demo: setup            ## the node demo: 3 nodes over DDS, 60 s simulated, measured vs predicted
	$(VENV)/bin/tire-ride demo --params config/ride.yaml

test: setup            ## the whole test suite
	$(VENV)/bin/python -m pytest -q -p no:cacheprovider test

setup:
	@bash scripts/setup_env.sh

report: setup          ## every thesis table beside this package's values
	$(VENV)/bin/tire-ride report

bench: setup           ## integrator and pipeline benchmarks (ratios against baselines of the same run)
	$(VENV)/bin/python -m bench.bench_integrator
	$(VENV)/bin/python -m bench.bench_pipeline

clean:
	rm -rf $(VENV) build
