# Set up and go:  make demo   |   make test
.PHONY: help bootstrap test demo lock clean kernel notebooks

PYTEST_ARGS ?=

help:
	@echo "make demo       one unloading trial of the simulated rig (bag + summary)"
	@echo "make test       bootstrap, then pytest (tests/ and jaw_sim_pkg/test/)"
	@echo "make bootstrap  create/refresh .venv and build ros2_ws (idempotent)"
	@echo "make lock       re-resolve requirements.in into requirements.lock"
	@echo "make clean      remove .venv and ros2_ws/{build,install,log,env.sh}"
	@echo "make bench      benchmarks: ratios against solve_ivp, OpenSim, the flop limit (~10 min;"
	@echo "                BENCH_ARGS=--quick); table in bench/out/results.md"
	@echo "make kernel     install the jaw-rig Jupyter kernel (this venv) for this user"
	@echo "make notebooks  run notebooks/*.ipynb on bags/experiment into reports/notebooks/*.html"

bootstrap:
	bash tools/bootstrap.sh

test:
	bash tools/run_tests.sh $(PYTEST_ARGS)

demo:
	@# one auto-triggered 100 N trial as fast as the machine allows, then the summary read
	@# back from the bag it wrote (bags/<timestamp>_<condition>.mcap, the newest one)
	bash tools/demo.sh -p auto_trigger:=true -p realtime:=false
	@bash -c '. ros2_ws/env.sh && summary'

lock:
	bash tools/lock_requirements.sh

clean:
	rm -rf .venv ros2_ws/build ros2_ws/install ros2_ws/log ros2_ws/env.sh

# Benchmarks (issue 7): bootstrap, OpenSim for the bench, then bench/run.py (~10 min; prints
# the table of ratios and writes bench/out/results.md). Arguments: make bench BENCH_ARGS=--quick
.PHONY: bench
BENCH_ARGS ?=
bench:
	bash bench/run.sh $(BENCH_ARGS)

# Notebooks (notebooks/README.md): the jaw-rig kernel, and the notebooks run to HTML reports
kernel: bootstrap
	@bash -c '. ros2_ws/env.sh && python notebooks/install_kernel.py'

notebooks: bootstrap
	@bash -c '. ros2_ws/env.sh && python notebooks/install_kernel.py --prefix .venv \
	  && jupyter nbconvert --execute --to html --output-dir reports/notebooks notebooks/*.ipynb'
