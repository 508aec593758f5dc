# hgeo-sim: `make demo` runs the generator on the default preset, `make test` runs the suite.
# Both create .venv when it is missing and install what they need, once.

PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
LLVM19 := /usr/lib/x86_64-linux-gnu/libLLVM-19.so
DEMO   ?= demo_out

.PHONY: all install system-deps demo test test-devkit lint clean

all: test

install: $(STAMP)

# Debian's libLLVM 19 for Mitsuba's llvm variant (the base image's LLVM 14/15 abort in the JIT).
# Installed only when running as root and absent; otherwise the renderer falls back to scalar_rgb.
system-deps:
	@if [ ! -e $(LLVM19) ] && [ "$$(id -u)" = "0" ] && command -v apt-get >/dev/null; then \
	  echo ">> apt-get install libllvm19"; \
	  DEBIAN_FRONTEND=noninteractive apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libllvm19 >/dev/null || \
	  echo "!! libllvm19 could not be installed; rendering will fall back to scalar_rgb"; \
	fi

$(STAMP): pyproject.toml
	@$(MAKE) --no-print-directory system-deps
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e '.[dev]'
	@touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/simdata generate default --out $(DEMO) --segments 2 --frames 10 --workers 2 --seed 0 --split train
	$(VENV)/bin/simdata generate default --out $(DEMO) --segments 1 --frames 10 --seed 1 --split val
	$(VENV)/bin/simdata validate $(DEMO)
	$(VENV)/bin/simdata preview $(DEMO) --out $(DEMO)/preview.png
	$(VENV)/bin/simdata preview $(DEMO) --sheet --out $(DEMO)/contact_sheet.png
	@echo ">> wrote $(DEMO)/ (OpenLane-V2 layout), $(DEMO)/preview.png and $(DEMO)/contact_sheet.png"

# The suite, with the official devkit's environment built first (`devkit`, once) where a Python 3.8
# is found, so that the parity and collection tests run; otherwise one line says why they skip.
test: $(STAMP) test-devkit
	$(VENV)/bin/python -m pytest -q -n 2 tests

test-devkit:
	@if [ -z "$(PYTHON38)" ]; then \
	  echo "!! no Python 3.8 (python3.8 on PATH or \$$HOME/.pyenv/versions/3.8*): the devkit parity and collection tests skip"; \
	elif ! $(MAKE) --no-print-directory devkit; then \
	  echo "!! make devkit failed (see above; pip needs PyPI): the devkit parity and collection tests skip"; \
	fi

lint: $(STAMP)
	$(VENV)/bin/ruff check simdata hgeo tests benchmarks

clean:
	rm -rf $(DEMO) .pytest_cache .ruff_cache

# The official OpenLane-V2 devkit (openlanev2==2.1.0) in its own Python 3.8 venv, for
# `make parity` and the devkit tests (tests/hgeo/metrics/test_devkit_parity.py and the collection
# tests); `make test` builds it when a Python 3.8 is there (a few minutes, once).
# Its own pin ortools==9.2.9972 is gone from PyPI; 9.3 still has pywrapgraph.
DEVKIT_VENV := .venv-devkit
# First interpreter that really is 3.8: python3.8 on PATH (a pyenv shim may exist but refuse), else pyenv's.
PYTHON38    ?= $(shell for p in $$(command -v python3.8 2>/dev/null) $(HOME)/.pyenv/versions/3.8*/bin/python; do \
                 "$$p" -c 'import sys; assert sys.version_info[:2] == (3, 8)' 2>/dev/null && { echo "$$p"; break; }; \
               done)

.PHONY: devkit parity

devkit: $(DEVKIT_VENV)/.installed

$(DEVKIT_VENV)/.installed:
	@if [ -z "$(PYTHON38)" ]; then \
	  echo "!! make devkit needs Python 3.8: no working python3.8 on PATH and none in \$$HOME/.pyenv/versions/3.8*/bin/python" >&2; \
	  exit 1; \
	fi
	@# a failed build leaves no half environment behind (the devkit tests look for its interpreter)
	"$(PYTHON38)" -m venv $(DEVKIT_VENV) && \
	$(DEVKIT_VENV)/bin/pip install -q --no-deps openlanev2==2.1.0 && \
	$(DEVKIT_VENV)/bin/pip install -q numpy==1.23.5 scipy shapely==2.0.1 similaritymeasures tqdm \
	  ortools==9.3.10497 scikit-learn iso3166 chardet opencv-python-headless==4.8.1.78 && \
	$(DEVKIT_VENV)/bin/python -c 'from openlanev2.centerline.evaluation import evaluate; from openlanev2.lanesegment.evaluation import evaluate' \
	  || { rm -rf $(DEVKIT_VENV); exit 1; }
	@touch $@

parity: $(STAMP) $(DEVKIT_VENV)/.installed
	OMP_NUM_THREADS=1 $(PY) benchmarks/devkit_parity.py --devkit-python $(DEVKIT_VENV)/bin/python
