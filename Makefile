# mbc-rig: the two commands of README.md, and the venv they bootstrap.
#
#   make sweep   the main job: the paper's sweep through the node graph (bootstraps .venv)
#   make test    ruff + mypy + pytest (bootstraps .venv on first use); what CI runs
#   make venv    only (re)build what changed in .venv
#
# The venv is incremental: requirements are re-installed only when requirements/lock.txt
# changes, the packages only when a package's setup.py/setup.cfg/package.xml/resource/config
# or the installer changes (stamp files in .venv/). `make distclean` removes it.

SHELL := /bin/bash
.SHELLFLAGS := -euo pipefail -c
.DEFAULT_GOAL := help
.DELETE_ON_ERROR:

# CPython 3.11: the ROS 2 Jazzy wheels (ros-jazzy-rclpy) are built for cp311 only.
ifeq ($(origin PYTHON),undefined)
PYTHON := $(shell command -v python3.11 2>/dev/null || echo python3)
endif
VENV ?= .venv
VENV_ABS := $(abspath $(VENV))
VENV_PY := $(VENV)/bin/python
PACKAGES := $(patsubst %/package.xml,%,$(sort $(wildcard src/*/package.xml)))
LOCK := requirements/lock.txt

REQUIREMENTS_STAMP := $(VENV)/.stamp-requirements
PACKAGES_STAMP := $(VENV)/.stamp-packages
PACKAGE_INPUTS := $(foreach p,$(PACKAGES),$(wildcard $(p)/setup.py $(p)/setup.cfg \
	$(p)/package.xml $(p)/resource $(p)/resource/* $(p)/config $(p)/config/* \
	$(p)/arms/*.yaml $(p)/tasks/*.yaml))
INSTALLER_INPUTS := $(wildcard tools/ament_venv/*.py tools/ros2_front_end/*.py)

# What ruff and mypy check: every tree that exists of these.
LINT_PATHS := $(wildcard src tests tools benchmarks)
MYPY_PATHS := $(wildcard $(foreach p,$(PACKAGES),$(p)/$(notdir $(p))) tests tools benchmarks)

# Every target runs with the venv on PATH and its ament index on AMENT_PREFIX_PATH (appended
# to an existing value, so a sourced workspace overlay still wins), the way `source
# .venv/bin/activate` would set them. PYTHONPATH is cleared: a ROS distro's (Python 3.12)
# site-packages must not shadow the venv's cp311 wheels.
export VIRTUAL_ENV := $(VENV_ABS)
export PATH := $(VENV_ABS)/bin:$(PATH)
empty :=
space := $(empty) $(empty)
export AMENT_PREFIX_PATH := $(subst $(space),:,$(strip $(VENV_ABS) \
	$(filter-out $(VENV_ABS),$(subst :, ,$(AMENT_PREFIX_PATH)))))
unexport PYTHONPATH
unexport PYTHONHOME
# DDS discovery stays on this machine unless the caller says otherwise.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

SWEEP_ARGS ?=
# Worker processes of `make sweep` (the node's own default is 1): one per core here.
SWEEP_JOBS ?= 2
BENCH_ARGS ?=
PYTEST_ARGS ?=

.PHONY: help venv browser sweep bench test lint typecheck pytest lock clean distclean

help:
	@echo "make sweep      run the main job: the paper's sweep through the node graph"
	@echo "                (ros2 run mbc_profiles sweep, SWEEP_JOBS=2 worker processes)"
	@echo "                [SWEEP_ARGS='--ros-args -p arms:=L363'] [SWEEP_JOBS=1]"
	@echo "make bench      every benchmark figure side by side (benchmarks/run.py) [BENCH_ARGS=...]"
	@echo "make test       ruff check, mypy and pytest (what .ci/run runs) [PYTEST_ARGS=...]"
	@echo "make venv       create/update .venv (pinned requirements + the three packages)"
	@echo "make browser    install Debian's chromium if missing (the report's headless test)"
	@echo "make lock       re-resolve requirements/lock.txt from requirements/dev.txt"
	@echo "make clean      remove caches;  make distclean: also remove .venv"

venv: $(PACKAGES_STAMP)

$(VENV)/pyvenv.cfg:
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info[:2] == (3, 11) else 1)' || { \
	  echo "error: PYTHON=$(PYTHON) is not CPython 3.11 (the ROS 2 Jazzy wheels need 3.11);" \
	       "run e.g. 'make PYTHON=/usr/bin/python3.11 $(MAKECMDGOALS)'" >&2; exit 1; }
	@echo "venv: creating $(VENV) with $$($(PYTHON) -c 'import sys; print(sys.executable, sys.version.split()[0])')"
	$(PYTHON) -m venv $(VENV)

$(REQUIREMENTS_STAMP): $(LOCK) $(VENV)/pyvenv.cfg
	@echo "venv: installing pinned requirements from $(LOCK)"
	$(VENV_PY) -m pip install --quiet --disable-pip-version-check --no-input \
	  --require-virtualenv -r $(LOCK)
	$(VENV_PY) -m pip check --disable-pip-version-check
	@touch $@

$(PACKAGES_STAMP): $(REQUIREMENTS_STAMP) $(PACKAGE_INPUTS) $(INSTALLER_INPUTS)
	@echo "venv: installing $(notdir $(PACKAGES)) (editable, ament layout)"
	$(VENV_PY) -m tools.ament_venv.ament_venv install --prefix $(VENV) $(PACKAGES)
	@touch $@

# The report test renders report.html in a real headless browser: Debian's chromium. Nothing
# is done when a chromium is on PATH already (or CHROMIUM names one); as root it is installed
# with apt-get, otherwise this fails and says what to run.
CHROMIUM ?= chromium

browser:
	@if command -v "$(CHROMIUM)" >/dev/null 2>&1; then exit 0; fi; \
	if [ "$$(id -u)" != 0 ]; then \
	  echo "error: $(CHROMIUM) is not installed and 'make' is not running as root, so it" \
	       "cannot install it; run 'sudo apt-get install --no-install-recommends chromium'" \
	       "(Debian) or set CHROMIUM=/path/to/chromium" >&2; exit 1; \
	fi; \
	echo "browser: installing Debian's chromium (apt-get) for the headless report test"; \
	export DEBIAN_FRONTEND=noninteractive; \
	apt-get update -qq && apt-get install -y -qq --no-install-recommends chromium >/dev/null; \
	command -v "$(CHROMIUM)" >/dev/null 2>&1 || { \
	  echo "error: apt-get installed chromium but '$(CHROMIUM)' is still not on PATH" >&2; \
	  exit 1; }

sweep: venv
	ros2 run mbc_profiles sweep --ros-args -p jobs:=$(SWEEP_JOBS) $(SWEEP_ARGS)

# Figures, never timed tests: batch, graph (+ peak memory), transport floor and real-time timer
# error, printed as figures and ratios and written to benchmarks/results/ (see README).
bench: venv
	$(VENV_PY) -m benchmarks.run $(BENCH_ARGS)

test: lint typecheck pytest

lint: venv
	$(VENV)/bin/ruff check $(LINT_PATHS)

typecheck: venv
	$(VENV)/bin/mypy $(MYPY_PATHS)

# MBC_REQUIRE_VENV=1: tests that need the installed venv (or the browser) fail, not skip, if
# it is missing; MBC_CHROMIUM tells the report test which browser `make browser` checked.
# PYTEST_WORKERS: pytest-xdist workers (the `ros`/`slow` tests stay one at a time in one of
# them: tests/conftest.py); PYTEST_WORKERS=0 runs everything in this process.
PYTEST_WORKERS ?= 2
pytest: venv browser
	MBC_REQUIRE_VENV=1 MBC_CHROMIUM="$(CHROMIUM)" $(VENV_PY) -m pytest \
	  -n $(PYTEST_WORKERS) --dist loadgroup $(PYTEST_ARGS)

lock:
	$(PYTHON) tools/lock_requirements.py --python $(PYTHON) --input requirements/dev.txt \
	  --output $(LOCK)

clean:
	rm -rf .pytest_cache .mypy_cache .ruff_cache .hypothesis
	find src tests tools -name __pycache__ -type d -prune -exec rm -rf {} +

distclean: clean
	rm -rf $(VENV)
