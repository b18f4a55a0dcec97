# Two commands do all set-up on a fresh machine with python3 (>= 3.10) and PyPI:
#   make run    runs formation_etc as a ROS 2 graph
#   make test   builds the documentation (warnings as errors) and runs the test suite
#   make docs   builds the documentation alone into doc/_build/html
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

$(STAMP): setup.py package.xml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test,doc]'
	touch $(STAMP)

venv: $(STAMP)

run: $(STAMP)
	$(VENV)/bin/auv-etc run formation_etc --plots runs/formation_etc/plots

# The diagrams of the documentation need graphviz's dot: Debian's package, installed here
# when missing and this is root (as on CI), else the build says what to install.
dot:
	@command -v dot >/dev/null 2>&1 || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null \
	  && echo 'make: installing graphviz (dot) for the diagrams of the documentation' \
	  && apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq graphviz >/dev/null; } \
	  || { echo 'make docs: the diagrams need graphviz (dot): apt-get install graphviz'; exit 1; }

docs: $(STAMP) dot
	$(PY) -m sphinx -W -n --keep-going -q -b html doc doc/_build/html
	@echo 'documentation: doc/_build/html/index.html'

test: docs
	$(PY) -m pytest -q test

reproduce: $(STAMP)
	$(PY) bench/reproduce.py --dt 0.01 0.005 0.02 --write-doc

bench: $(STAMP)
	$(PY) bench/bench_engine.py

figures: $(STAMP)
	$(PY) bench/figures.py

.PHONY: venv run test docs dot bench reproduce figures
