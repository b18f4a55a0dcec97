# Two commands do all set-up on a fresh machine with python3 (>= 3.10) and PyPI:
#   make run    runs formation_etc (the ROS 2 graph once it exists)
#   make test   runs the test suite
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

$(STAMP): setup.py package.xml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

venv: $(STAMP)

run: $(STAMP)
	$(VENV)/bin/auv-etc run formation_etc --plots runs/formation_etc/plots

test: $(STAMP)
	$(PY) -m pytest -q test

reproduce: $(STAMP)
	$(PY) bench/reproduce.py --dt 0.01 0.005 0.02 --write-readme

bench: $(STAMP)
	$(PY) bench/bench_engine.py

.PHONY: venv run test bench reproduce
