# skillblend: two commands do all set-up on a fresh machine.
#   make demo   the full reference study in simulation, report in report/
#   make test   lint + every test (unit, node, integration)
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
ENV := tools/env.sh
STAMP := $(VENV)/.skillblend-installed
PACKAGES := $(wildcard skillblend_*/package.xml)
SOURCES := $(shell find skillblend_* -name '*.py' -o -name '*.msg' -o -name '*.srv' -o -name '*.action' -o -name 'CMakeLists.txt' -o -name 'package.xml' -o -name '*.yaml' -o -name 'setup.cfg' 2>/dev/null)
PYTEST_ARGS ?=

.PHONY: all setup build test lint unit demo bench clean distclean

all: build

setup: $(STAMP)

$(STAMP): requirements.txt requirements-dev.txt constraints.lock tools/fix_ros_cmake.py tools/system_deps.sh
	tools/system_deps.sh
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --disable-pip-version-check -q -r requirements-dev.txt -c constraints.lock
	$(VENV)/bin/python tools/fix_ros_cmake.py $(VENV)
	touch $@

# colcon build, serialised with flock so that parallel runs in one tree do not collide.
build: install/.skillblend-built

install/.skillblend-built: $(STAMP) $(SOURCES)
	flock build.lock $(ENV) colcon --log-base build/colcon_log build --symlink-install \
	  --cmake-args -DBUILD_TESTING=OFF
	touch $@

lint: $(STAMP)
	$(ENV) ruff check .

test: build lint
	$(ENV) pytest $(PYTEST_ARGS)

demo: build
	$(ENV) skillblend demo --out report

bench: build
	$(ENV) python bench/run_all.py

clean:
	rm -rf build install log report build.lock

distclean: clean
	rm -rf $(VENV)
