# maglev: developer and CI entry points. GNU make; nothing to source or export.
#
#   make venv    build .venv (quick no-op when up to date)
#   make test    run the test suite
#
# .venv is rebuilt when requirements.txt, constraints.txt or any package's
# setup.py / setup.cfg / package.xml is newer than .venv/.stamp.

.DEFAULT_GOAL := help
SHELL := /bin/bash

PYTHON ?= python3
VENV   := .venv
VPY    := $(VENV)/bin/python
STAMP  := $(VENV)/.stamp

# Install order matters: later packages depend on earlier ones.
PKGS := maglev_description maglev_ros maglev_sim maglev_control maglev_driver maglev_experiments maglev_bringup maglev_tools
PKG_FILES := $(foreach p,$(PKGS),src/$(p)/setup.py src/$(p)/setup.cfg src/$(p)/package.xml)

# Build tools for the --no-build-isolation editable installs. The venv's own
# setuptools (65.5 from ensurepip) has no bdist_wheel, so PEP 660 editable
# builds fail with "invalid command 'bdist_wheel'"; setuptools >= 70.1 has it
# built in (colcon-core, for the colcon build test, needs < 80). pip >= 25.3
# never falls back to 'setup.py develop', whose [develop] script_dir would put
# console scripts in .venv/lib/<pkg>/.
BOOTSTRAP := pip==26.3 setuptools==79.0.1
PIP_OPTS  := --progress-bar off

.PHONY: help venv browser test demo bench clean constraints

help:
	@echo 'maglev targets:'
	@echo '  make venv         create/update .venv (requirements + constraints, editable packages)'
	@echo '  make test         run the test suite (.venv/bin/python -m pytest, two workers)'
	@echo '  make browser      install chromium + chromium-driver for the browser test (as root)'
	@echo '  make demo         run .venv/bin/maglev demo (stack, steps, bag under bags/, plot)'
	@echo '  make bench        run the benchmarks (python benchmarks/bench.py)'
	@echo '  make clean        remove .venv and caches'
	@echo '  make constraints  regenerate constraints.txt from a fresh venv of requirements.txt'
	@echo 'Extra pytest arguments: make test PYTEST_ARGS="-k name"'

$(VPY):
	$(PYTHON) -m venv $(VENV)

$(STAMP): requirements.txt constraints.txt $(PKG_FILES) | $(VPY)
	$(VPY) -m pip install $(PIP_OPTS) $(BOOTSTRAP)
	$(VPY) -m pip install $(PIP_OPTS) -r requirements.txt -c constraints.txt
	$(VPY) -m pip install $(PIP_OPTS) --no-deps --no-build-isolation \
	    $(foreach p,$(PKGS),-e src/$(p))
	@test -x $(VENV)/bin/maglev || { echo 'error: $(VENV)/bin/maglev was not installed' >&2; exit 1; }
	touch $@

# The loop's numerics compiled into numba's cache, so that nodes load them. numba keeps a
# compiled function together with the compiled functions it calls, and checks only its own
# file's time: after a change to a callee in another module the caller's cache is stale. So
# the cache is cleared and filled again whenever a source of the packages is newer.
NUMBA_STAMP := $(VENV)/.numba-cache
PY_SOURCES := $(shell find src -name '*.py')

$(NUMBA_STAMP): $(STAMP) $(PY_SOURCES)
	find src \( -name '*.nbi' -o -name '*.nbc' \) -delete
	$(VPY) -m maglev_experiments.closed_loop
	touch $@

venv: $(STAMP) $(NUMBA_STAMP)

# Two workers (pytest-xdist): the integration tests, one group, on one of them, one stack at a
# time; the unit and offline tests beside them, mostly on the other. PYTEST_WORKERS=0 runs
# everything in one process.
PYTEST_WORKERS ?= 2

# The browser test (tests/ros/test_view.py) drives Debian's chromium through chromedriver. Where
# either is missing: as root, apt-get installs them (after an apt-get update if the first try
# fails); otherwise this says what to install and goes on (the browser test then fails, naming
# it).
BROWSER_BINS := /usr/bin/chromium /usr/bin/chromedriver
BROWSER_APT  := DEBIAN_FRONTEND=noninteractive apt-get install -y chromium chromium-driver

browser:
	@missing=; for b in $(BROWSER_BINS); do [ -x $$b ] || missing="$$missing $$b"; done; \
	if [ -z "$$missing" ]; then exit 0; fi; \
	if [ "$$(id -u)" = 0 ]; then \
	    echo "make browser:$$missing missing: apt-get install chromium chromium-driver"; \
	    $(BROWSER_APT) || { apt-get update && $(BROWSER_APT); } || \
	        echo "make browser: could not install chromium chromium-driver (the browser test will fail)" >&2; \
	else \
	    echo "make browser:$$missing missing: run 'sudo apt-get install -y chromium chromium-driver' (or 'sudo make browser'); the browser test fails without them" >&2; \
	fi

test: venv browser
	$(VPY) -m pytest $(if $(filter 0,$(PYTEST_WORKERS)),,-n $(PYTEST_WORKERS) --dist loadgroup) $(PYTEST_ARGS)

demo: venv
	$(VENV)/bin/maglev demo

bench: venv
	$(VPY) benchmarks/bench.py

# Rebuilds the transitive pins: a throwaway venv with requirements.txt only,
# then its `pip freeze` minus the maglev packages.
constraints:
	rm -rf .venv-constraints
	$(PYTHON) -m venv .venv-constraints
	.venv-constraints/bin/python -m pip install $(PIP_OPTS) $(BOOTSTRAP)
	.venv-constraints/bin/python -m pip install $(PIP_OPTS) -r requirements.txt
	.venv-constraints/bin/python -m pip freeze \
	    | grep -E '^[A-Za-z0-9][A-Za-z0-9._-]*==[^ ]+$$' \
	    | grep -viE '^maglev[_-]' > constraints.txt.new
	grep -q '^setuptools==' constraints.txt.new || echo 'setuptools==79.0.1' >> constraints.txt.new
	mv constraints.txt.new constraints.txt
	rm -rf .venv-constraints

clean:
	rm -rf $(VENV) .venv-constraints .pytest_cache
	find . -path ./.git -prune -o \( -name __pycache__ -o -name '*.egg-info' \) -type d -prune -exec rm -rf {} +
