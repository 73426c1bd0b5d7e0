# drill_twin: `make demo` and `make test` set up everything from the pinned files.
# DDS must stay on loopback on these machines (and is the sane default for a local twin);
# real multi-machine deployments set their own ROS_AUTOMATIC_DISCOVERY_RANGE.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: venv browser demo test test-fast test-serial portable-generic portable-haswell bench clean

venv: $(STAMP)

$(STAMP): requirements.txt constraints.txt setup.py
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade 'pip==26.3'
	$(PY) -m pip install --quiet -r requirements.txt -c constraints.txt
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	$(VENV)/bin/drill-twin warm
	touch $(STAMP)

demo: venv
	$(VENV)/bin/drill-twin demo

# Debian's chromium for the dashboard's browser test (no browser download from elsewhere);
# without apt-get (or root) it says so, and that test then fails rather than skips.
browser:
	@command -v chromium >/dev/null 2>&1 || { \
	  if command -v apt-get >/dev/null 2>&1; then \
	    SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	    $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq --no-install-recommends chromium \
	      || echo "warning: could not install chromium with apt-get: the dashboard browser test will fail"; \
	  else echo "warning: chromium is missing and apt-get is not available: the dashboard browser test will fail"; fi; }

# The numerics that must not depend on the CPU run again with the kernels compiled for other
# CPUs (docs/testing.md, "Portability"): generic x86-64 (SSE2, no FMA unit: llvm.fma becomes a
# library call) and Haswell's AVX2 with every AVX-512 feature off, whatever this machine has.
PORTABLE_TESTS := test/test_simd.py test/test_normals.py test/test_step.py test/test_calibration_core.py
HASWELL_FEATURES := +64bit,+avx,+avx2,+bmi,+bmi2,+cmov,+cx16,+cx8,+f16c,+fma,+fxsr,+lzcnt,+mmx,+movbe,+pclmul,+popcnt,+sahf,+sse,+sse2,+sse3,+sse4.1,+sse4.2,+ssse3,+xsave,-avx512f

# `drill-twin warm` first: after a pull that changed the core the kernels compile here (about a
# minute), not inside the first test that starts a node; with a warm cache it takes a second or two.
# The suite runs on two worker processes, a test file at a time each (pytest-xdist --dist loadfile),
# each worker in a ROS domain of its own (test/conftest.py), so their graphs never meet.
test: venv browser
	$(VENV)/bin/drill-twin warm
	$(PY) -m pytest -q -p no:cacheprovider -n 2 --dist loadfile test
	$(MAKE) --no-print-directory -j2 --output-sync=target portable-generic portable-haswell

# the two portable reruns side by side (each compiles the kernels for its CPU: one core each);
# each one's output comes out whole when it ends
portable-generic: venv
	NUMBA_CPU_NAME=generic $(PY) -m pytest -q -p no:cacheprovider -m numerics $(PORTABLE_TESTS)

portable-haswell: venv
	NUMBA_CPU_NAME=haswell NUMBA_CPU_FEATURES=$(HASWELL_FEATURES) $(PY) -m pytest -q -p no:cacheprovider -m numerics $(PORTABLE_TESTS)

# unit and numerics tests that are not marked slow: no DDS, no browser; on two worker processes
test-fast: venv
	$(VENV)/bin/drill-twin warm
	$(PY) -m pytest -q -p no:cacheprovider -n 2 -m "(unit or numerics) and not slow" test

# the whole suite in one process, one test after the other (`make test` runs it on two workers)
test-serial: venv browser
	$(VENV)/bin/drill-twin warm
	$(PY) -m pytest -q -p no:cacheprovider test

bench: venv
	$(PY) benchmarks/bench_core.py
	$(PY) benchmarks/bench_montecarlo.py --seconds 20
	$(PY) benchmarks/bench_kernel.py
	$(PY) benchmarks/bench_ros.py --only lockstep
	$(PY) benchmarks/bench_ros.py --only realtime
	$(PY) benchmarks/bench_view.py

clean:
	rm -rf $(VENV) build install log *.egg-info
