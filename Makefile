# The README's two commands: `make test` and `make demo`. Both create (or reuse) .venv with Python 3.12,
# install the project in editable mode, then run. Nothing here downloads model weights or datasets.
SHELL := /bin/bash
PYTHON ?= $(shell command -v python3.12 || echo python3)
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
# Headless MuJoCo on the CPU; no Hub traffic; glibc's allocator tuned so that training does not spend a
# quarter of its time in page faults (measured on the reference code: its training step ran 1.5x faster).
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl
export HF_HUB_OFFLINE ?= 1
export MALLOC_MMAP_MAX_ ?= 0
export MALLOC_TRIM_THRESHOLD_ ?= 68719476736
export TOKENIZERS_PARALLELISM ?= false
# OMP_WAIT_POLICY is left to the user: OpenMP's default spin-waiting is 1.5x faster for training on an idle
# machine, but 10x slower when other busy processes share the two cores (then export OMP_WAIT_POLICY=PASSIVE).
# See the README's benchmark notes (OMP_WAIT_POLICY=PASSIVE make bench vs make bench).

.PHONY: install test demo bench clean

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	@$(PY) -c 'import sys; assert sys.version_info >= (3, 12), f"need Python >= 3.12 in $(VENV), got {sys.version}"'
	$(PY) -m pip install --upgrade --quiet pip
	$(PY) -m pip install --quiet -e ".[test,datatrove]"
	@touch $(STAMP)

install: $(STAMP)

test: $(STAMP)
	$(PY) -m pytest tests

demo: $(STAMP)
	$(PY) examples/quickstart.py --output outputs/quickstart

bench: $(STAMP)
	$(PY) benchmarks/bench_policy.py

clean:
	rm -rf $(VENV) outputs .pytest_cache
