# hems_vibration — set-up, tests and the demo.
#   make test   set up (if needed) and run the test suite
#   make demo   set up (if needed) and run the main job on the demo helicopter
#   make setup  only the set-up: .venv, ROS 2 Jazzy wheels, interfaces, this package
# Set-up is idempotent and driven by stamp files in .venv/: a second run with
# nothing changed does no work; a changed .msg file rebuilds the interfaces.

PYTHON   ?= python3
VENV     := .venv
VPY      := $(VENV)/bin/python
STAMPS   := $(VENV)/.stamps
MSG_SRC  := $(wildcard msg_defs/msg/*.msg) msg_defs/CMakeLists.txt msg_defs/package.xml

# Loopback only, always: every ROS 2 process started from here binds every DDS
# socket to 127.0.0.1, in a domain of its own. tools/ros_env.sh decides the
# variables (ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT together with
# FASTRTPS_DEFAULT_PROFILES_FILE=config/dds/fastdds_loopback.xml, never one
# alone; ROS_LOG_DIR, default out/ros_log, a value you set is kept); make
# stops if it refuses.
ROS_ENV := $(shell tools/ros_env.sh --print)
ifeq ($(filter ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT,$(ROS_ENV)),)
$(error tools/ros_env.sh refused the ROS 2 environment (see above))
endif
$(foreach assignment,$(ROS_ENV),$(eval export $(assignment)))
export ROS_DOMAIN_ID ?= 77
export PYTHONDONTWRITEBYTECODE := 1

PYTEST_ARGS ?=

.PHONY: setup test-setup test demo bench clean distclean
.DEFAULT_GOAL := test

setup: $(STAMPS)/package $(STAMPS)/nastran $(STAMPS)/bytecode

$(STAMPS)/venv:
	@tools/check_prereqs.sh $(PYTHON)
	$(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install --quiet --upgrade "pip==26.3"
	@mkdir -p $(STAMPS) && touch $@

$(STAMPS)/deps: $(STAMPS)/venv requirements.txt constraints.txt
	$(VPY) -m pip install --quiet -r requirements.txt -c constraints.txt
	$(VPY) tools/fix_ros_wheels.py $(VENV)
	@touch $@

$(STAMPS)/msgs: $(STAMPS)/deps $(MSG_SRC)
	@command -v cmake >/dev/null || { echo "cmake missing: apt-get install cmake" >&2; exit 1; }
	rm -rf build/msgs && mkdir -p build
	AMENT_PREFIX_PATH=$(abspath $(VENV)) cmake -S msg_defs -B build/msgs -Wno-dev \
	  -DCMAKE_PREFIX_PATH=$(abspath $(VENV)) -DCMAKE_INSTALL_PREFIX=$(abspath $(VENV)) \
	  -DPython3_EXECUTABLE=$(abspath $(VPY)) -DBUILD_TESTING=OFF > build/msgs.log 2>&1 \
	  || { cat build/msgs.log >&2; exit 1; }
	AMENT_PREFIX_PATH=$(abspath $(VENV)) cmake --build build/msgs -j2 >> build/msgs.log 2>&1 \
	  || { tail -50 build/msgs.log >&2; exit 1; }
	cmake --install build/msgs >> build/msgs.log 2>&1 || { tail -20 build/msgs.log >&2; exit 1; }
	$(VPY) -c "from hems_vibration_msgs.msg import SignalBlock, CabinLayout, SubjectRating, VibrationIndex, LayoutScore, LayoutRanking, PlotPoints"
	@touch $@

$(STAMPS)/package: $(STAMPS)/msgs setup.py setup.cfg package.xml
	$(VPY) -m pip install --quiet --no-deps --no-build-isolation -e .
	@touch $@

# The package's bytecode, compiled once. PYTHONDONTWRITEBYTECODE (exported above, and often set
# by the environment) keeps Python from caching it, so every process compiled the whole package
# again: 0.2 s of a subject node's 0.6 s of imports, nine times over in a graph of one process per
# node. compileall writes it whatever that variable says; Python still reads it, checked against
# each source's mtime, so a module edited since is compiled from source until the next set-up.
PY_SRC := $(shell find hems_vibration -name '*.py')
$(STAMPS)/bytecode: $(STAMPS)/package $(PY_SRC)
	$(VPY) -m compileall -q hems_vibration
	@touch $@

# The NASTRAN tool venv: pyNastran (OP2/BDF) needs numpy < 2, the project numpy 2,
# so it gets an interpreter of its own; hems_vibration.vehicle.nastran runs its
# adapter there as a subprocess. Every package pinned, no other dependency pulled.
# The venv has no pip of its own: the main venv's pip installs into it (--python),
# which saves the seconds ensurepip takes.
$(STAMPS)/nastran: $(STAMPS)/venv tools/nastran-requirements.txt
	rm -rf $(VENV)/nastran
	$(PYTHON) -m venv --without-pip $(VENV)/nastran
	$(VPY) -m pip --python $(VENV)/nastran/bin/python install --quiet --disable-pip-version-check \
	  --no-deps -r tools/nastran-requirements.txt
	$(VENV)/nastran/bin/python -c "import pyNastran, pyNastran.op2.op2, pyNastran.bdf.bdf; assert pyNastran.__version__ == '1.4.1'"
	@touch $@

# What only the tests need beyond setup: a headless browser for the report
# page test (Debian's chromium; set-up never fails on it, the test then skips
# and says why). Re-checked when tools/browser.sh changes.
test-setup: setup $(STAMPS)/browser

$(STAMPS)/browser: tools/browser.sh
	@tools/browser.sh $@

test: test-setup
	$(VPY) -m pytest test $(PYTEST_ARGS)

# The main job: (1) rank the candidate cabin layouts of the demo helicopter
# (nominal plant and the plant with strut absorbers, every cost matrix);
# (2) run the live ROS 2 graph on the shipped flight-test strut bag as fast as
# the graph consumes, print the final ratings, VI and ranking, log every topic
# to MCAP under out/.
demo: setup
	@mkdir -p out/ranking
	$(VPY) -m hems_vibration.cli rank --config config/cabin/demo_cabin.yaml \
	  --png-dir out/ranking --json out/ranking/ranking.json --csv out/ranking/ranking.csv
	@echo
	@echo "Figures and tables of the ranking are in out/ranking/ (open the PNG files)."
	@echo
	$(VPY) -m hems_vibration.cli graph --config config/nodes/demo.yaml --record-dir out --log-level warn

bench: setup
	@for b in bench/*.py; do echo "== $$b"; $(VPY) $$b || exit 1; done

clean:
	rm -rf build out .pytest_cache

distclean: clean
	rm -rf $(VENV)
