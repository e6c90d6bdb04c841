# ehpf_ros: set-up, tests and the main job for a machine without ROS (a venv with the Jazzy
# wheels from PyPI). In a Jazzy workspace use colcon instead (see README.md).
SHELL := /bin/bash
.ONESHELL:
.SHELLFLAGS := -eu -o pipefail -c

VENV     := .venv
PY       := $(VENV)/bin/python
STAMP    := $(VENV)/.setup-stamp
OUT      ?= out
SEED     ?= 0
ATTEMPTS ?= 3
PYTEST_ARGS ?=
# pip warns about every local index folder a machine lacks; keep real messages only.
QUIET_PIP := 2>&1 | { grep -v "^WARNING: Location '" || true; }

.PHONY: setup test demo bench lint clean

# The venv is rebuilt only when one of these files changed since the last set-up.
$(STAMP): requirements.txt setup.py setup.cfg package.xml
	@if [ ! -x $(PY) ]; then
	  interp=$$(tools/find-python)
	  echo "make setup: creating $(VENV) with $$interp ($$($$interp --version))"
	  $$interp -m venv $(VENV)
	fi
	$(PY) -m pip install --quiet --disable-pip-version-check --upgrade pip $(QUIET_PIP)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt $(QUIET_PIP)
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps -e . $(QUIET_PIP)
	touch $(STAMP)
	echo "make setup: $(VENV) is ready; console scripts are in $(VENV)/bin/"

setup: $(STAMP)

test: $(STAMP)
	$(PY) -m pytest $(PYTEST_ARGS)

lint: $(STAMP)
	$(PY) -m pytest -m linter $(PYTEST_ARGS)

demo: $(STAMP)
	for world in two_walls house; do
	  $(VENV)/bin/experiment --world $$world --attempts $(ATTEMPTS) --seed $(SEED) \
	    --out $(OUT)/$$world
	done
	echo "make demo: results in $(OUT)/two_walls and $(OUT)/house (results.json, report.png)"

bench: $(STAMP)
	for b in bench/*_bench.py; do $(PY) $$b; done

clean:
	rm -rf $(VENV) build install log $(OUT) *.egg-info
