# The two commands a new user needs: both set up .venv themselves.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: test demo lint bench bench-peers clean

# setup.py builds the ray kernel (sim/render/kernel.c) into the package: an edit reinstalls
$(STAMP): pyproject.toml setup.py sim/render/kernel.c
	$(PYTHON) -c 'import sys; sys.exit(sys.version_info < (3, 11))' || \
	  { echo "spectral-rig needs Python >= 3.11 (PYTHON=$(PYTHON))"; exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[all,test]'
	touch $(STAMP)

# the suite is CPU-bound on one core: a worker per core (at most 4) halves it on 2 cores
# (docs/benchmarks.md, "The test suite")
test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -q --numprocesses=auto --maxprocesses=4

demo: $(STAMP)
	$(VENV)/bin/rig demo

bench: $(STAMP)
	$(VENV)/bin/rig bench colour

# Optional: Mitsuba 3 (LLVM backend: libLLVM >= 16, Debian's libllvm19) and pyradiance,
# timed on the same scenes as our renderer in the same run (docs/benchmarks.md)
LLVM_LIB ?= /usr/lib/x86_64-linux-gnu/libLLVM.so.19.1
bench-peers: $(STAMP)
	@test -f $(LLVM_LIB) || { command -v apt-get >/dev/null && \
	  DEBIAN_FRONTEND=noninteractive apt-get install -y libllvm19; } || \
	  { echo "bench-peers: libLLVM >= 16 is needed (Debian: apt-get install libllvm19); set LLVM_LIB"; exit 1; }
	$(PY) -m pip install -q -e '.[peers]'
	DRJIT_LIBLLVM_PATH=$(LLVM_LIB) $(VENV)/bin/rig bench peers

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache sim/render/librigkernel.*
