# truss_assembly: set-up, tests and the main job from nothing, with ROS 2 Jazzy from PyPI.
#
#   make test   venv + interfaces + editable install (+ Debian's chromium when missing),
#               then ruff and pytest
#   make run    the same set-up, then `truss-cell run`
#
# Everything goes into .venv (Python 3.11): the pinned wheels of requirements.txt (ROS 2
# Jazzy included), the interface package truss_assembly_interfaces built from msg_defs/
# with cmake and installed into the venv prefix (so `from truss_assembly_interfaces.msg
# import Truss` works in .venv/bin/python with nothing sourced), and truss_assembly as an
# editable install. Stamps in .venv/.stamps depend on their inputs, so a second `make test`
# rebuilds nothing; `make clean` removes .venv (stamps, build tree and all).
# On a normal ROS 2 install use colcon instead (README.md).

PYTHON_BASE ?= python3.11
VENV        := .venv
PY          := $(VENV)/bin/python
STAMPS      := $(VENV)/.stamps
IFACE_BUILD := $(VENV)/build/truss_assembly_interfaces
JOBS        ?= $(shell nproc 2>/dev/null || echo 2)
PYTEST_ARGS ?=

MSG_DEFS     := $(shell find msg_defs -type f -not -name '*~' | LC_ALL=C sort)
PKG_INPUTS   := setup.py setup.cfg package.xml pyproject.toml resource/truss_assembly \
                $(wildcard config/*.yaml config/*/*.yaml launch/*.launch.py)

.PHONY: all venv interfaces install browser test lint pytest run clean

all: install

venv: $(STAMPS)/venv
interfaces: $(STAMPS)/interfaces
install: $(STAMPS)/install

$(STAMPS)/venv: requirements.txt
	@command -v $(PYTHON_BASE) >/dev/null || { echo "make: $(PYTHON_BASE) not found (Python 3.11 is needed)"; exit 1; }
	test -x $(PY) || $(PYTHON_BASE) -m venv $(VENV)
	@# -qq: errors only (this machine's pip config warns about every missing local index page)
	$(PY) -m pip install -qq --disable-pip-version-check -r requirements.txt
	$(PY) -c "import rclpy, numpy, scipy, numba, yaml, rosbags, zenoh"
	@# the venv is an ament prefix: let ament_index_python find it with nothing sourced
	$(PY) -c "import sysconfig, pathlib; pathlib.Path(sysconfig.get_paths()['purelib'], 'truss_assembly_ament_prefix.pth').write_text('import os, sys; os.environ.setdefault(\"AMENT_PREFIX_PATH\", sys.prefix)\n')"
	@mkdir -p $(STAMPS) && touch $@

# rosidl against the wheels: AMENT_PREFIX_PATH/CMAKE_PREFIX_PATH = the venv, and
# tools/wheel_include_fix.cmake drops the wheels' stale include dirs (see that file).
$(STAMPS)/interfaces: $(STAMPS)/venv $(MSG_DEFS) tools/wheel_include_fix.cmake
	@for tool in cmake c++ cc; do command -v $$tool >/dev/null || { \
	  echo "make: '$$tool' not found; msg_defs needs cmake and a C/C++ compiler" \
	       "(Debian/Ubuntu: apt-get install cmake g++)" >&2; exit 1; }; done
	@mkdir -p $(VENV)/build
	@# uninstall the previous build's files first (a removed .msg leaves nothing behind)
	if [ -f $(IFACE_BUILD)/install_manifest.txt ]; then \
	  xargs -d '\n' rm -f < $(IFACE_BUILD)/install_manifest.txt; fi
	AMENT_PREFIX_PATH="$(abspath $(VENV))" CMAKE_PREFIX_PATH="$(abspath $(VENV))" \
	  cmake -S msg_defs -B $(IFACE_BUILD) -Wno-dev \
	    -DCMAKE_INSTALL_PREFIX="$(abspath $(VENV))" \
	    -DCMAKE_BUILD_TYPE=Release \
	    -DPython3_EXECUTABLE="$(abspath $(PY))" \
	    -DBUILD_TESTING=OFF \
	    -DCMAKE_PROJECT_INCLUDE="$(abspath tools/wheel_include_fix.cmake)" \
	    > $(VENV)/build/interfaces-configure.log \
	  || { cat $(VENV)/build/interfaces-configure.log; exit 1; }
	cmake --build $(IFACE_BUILD) -j $(JOBS) > $(VENV)/build/interfaces-build.log \
	  || { tail -50 $(VENV)/build/interfaces-build.log; exit 1; }
	cmake --install $(IFACE_BUILD) > $(VENV)/build/interfaces-install.log
	cd /tmp && $(abspath $(PY)) -c "from truss_assembly_interfaces.msg import Truss; from truss_assembly_interfaces.srv import PlanTrajectory; from truss_assembly_interfaces.action import ExecuteAssembly"
	@touch $@

# --no-build-isolation: build with the pinned setuptools of the venv (no index access).
$(STAMPS)/install: $(STAMPS)/venv $(PKG_INPUTS)
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	test -x $(VENV)/bin/truss-cell
	@touch $@

lint: $(STAMPS)/venv
	$(VENV)/bin/ruff check .

# The browser test (test/test_viewer_run.py) opens `truss-cell view --web` in Debian's
# chromium, driven by Playwright (never a browser download). Installed here when missing and
# apt-get can (root); otherwise that test fails and says why (under make test it never skips).
CHROMIUM ?= /usr/bin/chromium
browser:
	@if [ ! -x "$(CHROMIUM)" ]; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "make: installing Debian's chromium (browser test)"; mkdir -p $(VENV)/build; \
	    { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
	        chromium; } > $(VENV)/build/chromium-install.log 2>&1 \
	      || { tail -20 $(VENV)/build/chromium-install.log; \
	           echo "make: apt-get install chromium failed: the browser test will fail" >&2; }; \
	  else echo "make: $(CHROMIUM) missing and apt-get not usable here (needs root):" \
	            "the browser test will fail (apt-get install chromium)" >&2; fi; fi

# TRUSS_ASSEMBLY_REQUIRE_ROS=1: a ROS test that cannot import rclpy or the interfaces fails
# instead of skipping. pytest's status 5 (no test collected) fails with a clear message.
pytest: $(STAMPS)/interfaces $(STAMPS)/install browser
	@rc=0; TRUSS_ASSEMBLY_REQUIRE_ROS=1 TRUSS_ASSEMBLY_CHROMIUM="$(CHROMIUM)" $(PY) -m pytest $(PYTEST_ARGS) || rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "make: pytest collected no tests" >&2; fi; exit $$rc

test: lint pytest

run: $(STAMPS)/interfaces $(STAMPS)/install
	$(VENV)/bin/truss-cell run

clean:
	rm -rf $(VENV) build truss_assembly.egg-info
