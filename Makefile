# The project's two commands: `make run` (the main job) and `make test` (the whole suite).
# DDS stays on loopback in every process started from here, unless the caller set otherwise.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export PYTHONPATH := $(CURDIR)$(if $(PYTHONPATH),:$(PYTHONPATH))

SHELL := /bin/bash
.SHELLFLAGS := -o pipefail -c
PYTHON ?= python3
# this machine's pip configuration names index folders that may not exist: quiet that noise
QUIET_PIP := 2>&1 | { grep -v 'is ignored: it is neither a file nor a directory' || true; }
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: venv run test lint bench clean

venv: $(STAMP)

$(STAMP): requirements.txt setup.py
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet -r requirements.txt $(QUIET_PIP)
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e . $(QUIET_PIP)
	touch $(STAMP)

run: $(STAMP)
	$(PY) -m ehservo_ros.cli suite

test: $(STAMP)
	$(PY) -m pytest

lint: $(STAMP)
	$(PY) -m pytest test/test_lint.py

clean:
	rm -rf build install log .pytest_cache
