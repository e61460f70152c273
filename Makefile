# LiCS — every target does whatever set-up it still needs on a fresh Debian 12 machine, and is idempotent.
SHELL := /bin/bash
.DEFAULT_GOAL := help

ROOT    := $(CURDIR)
VENV    := $(ROOT)/.venv
PY      := $(VENV)/bin/python
WS      := $(ROOT)/build/ws
# The venv first (one interpreter for rospy and torch), then Debian's /usr/bin ahead of any pyenv shims.
RUNENV  := PATH="$(VENV)/bin:/usr/bin:/bin:$$PATH" ROS_HOSTNAME=localhost ROS_HOME="$(ROOT)/build/ros_home" PYTHONDONTWRITEBYTECODE=1
APT_PKGS := build-essential python3-venv \
  catkin python3-rospy python3-rostest python3-roslaunch python3-rosbag python3-rosmaster rosbash rosout \
  libroscpp-dev librostest-dev libnodeletlib-dev libnodeletlib-tools pluginlib-dev \
  libtf2-ros-dev libtf2-eigen-dev libtf2-geometry-msgs-dev libeigen3-dev \
  libsensor-msgs-dev libgeometry-msgs-dev libnav-msgs-dev libmove-base-msgs-dev libactionlib-dev \
  python3-sensor-msgs python3-geometry-msgs python3-nav-msgs python3-move-base-msgs python3-actionlib \
  libgtest-dev googletest python3-nose catkin-lint catkin-tools \
  python3-rostopic python3-rosnode python3-tf2-ros python3-rosgraph-msgs python3-visualization-msgs

# Everything at the top of the repo but the build outputs and the venv goes into the workspace's package folder.
PKG_ITEMS := $(filter-out build .venv,$(wildcard *))

.PHONY: help setup apt venv build test demo bench clean

help:
	@echo "make setup   apt packages, .venv, catkin build (build/ws); leaves .venv/bin/lics"
	@echo "make test    ruff, catkin_lint, pytest, gtest, rostest; prints 'N passed, N failed'"
	@echo "make demo    one closed-loop BARN trial in the package's simulator on a generated world"
	@echo "make bench   the benchmarks (lics perf --json, fast lics bench)"

setup: apt venv build

apt:
	@if dpkg-query -W -f='$${Status}\n' $(APT_PKGS) 2>/dev/null | grep -vq 'install ok installed' \
	    || [ "$$(dpkg-query -W -f='$${Status}\n' $(APT_PKGS) 2>/dev/null | wc -l)" -ne "$(words $(APT_PKGS))" ]; then \
	  echo "[setup] installing Debian packages"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $(APT_PKGS) >/dev/null; \
	else echo "[setup] Debian packages present"; fi

venv: $(VENV)/.stamp-requirements

$(VENV)/.stamp-requirements: requirements.txt requirements-runtime.txt setup.py | apt
	@echo "[setup] python venv at $(VENV)"
	@[ -x $(PY) ] || /usr/bin/python3 -m venv --system-site-packages $(VENV)
	@$(PY) -m pip install -q --disable-pip-version-check -r requirements.txt
	@$(PY) -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation -e .
	@touch $@

build: venv
	@# The package in the workspace is a real folder of links to the repo's top-level entries (not a link to the
	@# repo itself, which holds build/ and .venv/: roslaunch's file search would recurse into them).
	@[ ! -L $(WS)/src/lics ] || rm $(WS)/src/lics
	@mkdir -p $(WS)/src/lics build/ros_home
	@for f in $(PKG_ITEMS); do ln -sfn $(ROOT)/$$f $(WS)/src/lics/$$f; done
	@find $(WS)/src/lics -maxdepth 1 -xtype l -delete
	@grep -qs "$(VENV)/bin/python" $(WS)/build/CMakeCache.txt || rm -rf $(WS)/build $(WS)/devel
	@echo "[setup] catkin_make in $(WS)"
	@cd $(WS) && $(RUNENV) catkin_make -DPYTHON_EXECUTABLE=$(PY) -DCMAKE_BUILD_TYPE=Release \
	    -DCATKIN_ENABLE_TESTING=ON > $(ROOT)/build/catkin_make.log 2>&1 \
	  || { tail -40 $(ROOT)/build/catkin_make.log; exit 1; }
	@cd $(WS) && $(RUNENV) catkin_make tests > $(ROOT)/build/catkin_make_tests.log 2>&1 \
	  || { tail -40 $(ROOT)/build/catkin_make_tests.log; exit 1; }

test: setup
	@$(RUNENV) $(PY) tools/run_tests.py --workspace $(WS)

demo: setup
	@$(RUNENV) bash tools/demo.sh

bench: setup
	@$(RUNENV) bash tools/bench.sh

clean:
	rm -rf build
