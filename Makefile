# The two set-up commands of the README:
#   make test    create .venv, install everything (Debian EGL packages included), lint, run the suite
#   make train   train the default climbing experiment in local single-node mode
# PYTHON: the interpreter of the venv. Default: python3 when it is 3.11 or newer, else the newest python3.X
# (X >= 11) that runs; `make test PYTHON=python3.13` picks one. constraints.txt pins what gets installed.
PY_CANDIDATES := python3 python3.14 python3.13 python3.12 python3.11
PY_OK := import sys; sys.exit(sys.version_info < (3, 11))
PYTHON ?= $(firstword $(foreach p,$(PY_CANDIDATES),$(shell command -v $(p) >/dev/null 2>&1 && $(p) -c '$(PY_OK)' >/dev/null 2>&1 && echo $(p))))
VENV   ?= .venv
CONSTRAINTS ?= constraints.txt
BIN    := $(VENV)/bin
EGL_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: test lint pytest install system-deps train clean

test: install lint pytest

system-deps:
	@if ! dpkg -s $(EGL_PACKAGES) >/dev/null 2>&1; then \
	  if [ "$$(id -u)" = 0 ]; then apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(EGL_PACKAGES); \
	  else sudo apt-get update -qq && sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(EGL_PACKAGES); fi; \
	fi

$(BIN)/python:
	@if [ -z "$(PYTHON)" ]; then \
	  echo "make: no Python 3.11 or newer found (tried: $(PY_CANDIDATES)); install one or pass PYTHON=/path/to/python3.X" >&2; \
	  exit 1; fi
	$(PYTHON) -m venv $(VENV)

# torch is installed on its own first so that pip takes the pinned CPU build (from the local wheel folder
# here) and never a CUDA one; everything then installs at the versions of constraints.txt.
install: system-deps $(BIN)/python
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -c $(CONSTRAINTS) torch
	$(BIN)/python -m pip install -q -c $(CONSTRAINTS) -e '.[dev]'

lint:
	$(BIN)/ruff check .

pytest:
	$(BIN)/python -m pytest -q --durations=15 tests

train: system-deps $(BIN)/python
	@$(BIN)/python -c "import torch" 2>/dev/null || $(MAKE) install
	$(BIN)/climb train configs/default.yaml

clean:
	rm -rf $(VENV) runs .pytest_cache .ruff_cache
