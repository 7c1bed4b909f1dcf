# The README's two commands: `make demo` (set up, plan a bundled part) and `make test` (set up, run
# the suite). Everything is installed into .venv from the package registries.
SHELL := /bin/bash
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
OUT ?= out/demo
SAMPLE ?= samples/domed_star.stl
ABS_VENV := $(abspath $(VENV))
# The ROS interface package is built with CMake into the venv, which the ROS wheels make a ROS prefix.
INTERFACES := $(wildcard interfaces/CMakeLists.txt interfaces/package.xml interfaces/*/*.msg \
	interfaces/*/*.srv interfaces/*/*.action)
ROS_BUILD_ENV := PATH=$(ABS_VENV)/bin:$$PATH AMENT_PREFIX_PATH=$(ABS_VENV) CMAKE_PREFIX_PATH=$(ABS_VENV)
CMAKE_INTO_VENV := -DCMAKE_INSTALL_PREFIX=$(ABS_VENV) -DPython3_EXECUTABLE=$(ABS_VENV)/bin/python \
	-DBUILD_TESTING=OFF --log-level=WARNING
# launch and launch_ros are not on PyPI: their Jazzy sources, and composition_interfaces that
# launch_ros imports, come from the vendored copy beside the repository when it is there.
LAUNCH_VENDOR ?= $(wildcard $(abspath ../shared/vendor/ros2-launch-jazzy))
# control_msgs (FollowJointTrajectory, the action the executor serves and the planner sends) has
# no wheel either: built from its vendored Jazzy sources when they are there, with launch's
# CMake include fix; without them the action parts say so and their tests skip.
CONTROL_MSGS_VENDOR ?= $(wildcard $(abspath ../shared/vendor/control-msgs-jazzy/control_msgs))

# Network rule: every ROS process started from here keeps DDS discovery on loopback.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_LOG_DIR ?= $(CURDIR)/log/ros

.PHONY: setup browser demo test bench clean

setup: $(STAMP)

$(STAMP): requirements.txt setup.py setup.cfg package.xml $(INTERFACES)
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.txt
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	$(ROS_BUILD_ENV) cmake -S interfaces -B build/interfaces $(CMAKE_INTO_VENV) >/dev/null
	$(ROS_BUILD_ENV) cmake --build build/interfaces -j2 >/dev/null
	cmake --install build/interfaces >/dev/null
ifneq ($(LAUNCH_VENDOR),)
	$(ROS_BUILD_ENV) cmake -S $(LAUNCH_VENDOR)/rcl_interfaces/composition_interfaces \
		-B build/composition_interfaces $(CMAKE_INTO_VENV) \
		-DCMAKE_PROJECT_INCLUDE=$(LAUNCH_VENDOR)/cmake/pypi_wheels_include_fix.cmake >/dev/null
	$(ROS_BUILD_ENV) cmake --build build/composition_interfaces -j2 >/dev/null
	cmake --install build/composition_interfaces >/dev/null
	rm -rf build/launch_py && mkdir -p build/launch_py
	cp -r $(LAUNCH_VENDOR)/launch/launch $(LAUNCH_VENDOR)/launch_ros/launch_ros build/launch_py/
	chmod -R u+w build/launch_py
	$(PY) -m pip install --quiet --no-deps --no-build-isolation build/launch_py/launch \
		build/launch_py/launch_ros
endif
ifneq ($(and $(CONTROL_MSGS_VENDOR),$(LAUNCH_VENDOR)),)
	$(ROS_BUILD_ENV) cmake -S $(CONTROL_MSGS_VENDOR) -B build/control_msgs $(CMAKE_INTO_VENV) \
		-DCMAKE_PROJECT_INCLUDE=$(LAUNCH_VENDOR)/cmake/pypi_wheels_include_fix.cmake >/dev/null
	$(ROS_BUILD_ENV) cmake --build build/control_msgs -j2 >/dev/null
	cmake --install build/control_msgs >/dev/null
endif
	touch $(STAMP)

demo: setup
	$(VENV)/bin/curved-deposition plan $(SAMPLE) --out $(OUT)
	# The ROS side: planner and executor nodes as processes, a service call, the loopback run.
	$(PY) -m curved_deposition.ros.demo $(SAMPLE) --out $(OUT)/ros

# Headless Chromium for the HTML viewer test: Debian packages, installed only when missing (root).
browser:
	@command -v chromium >/dev/null && command -v chromedriver >/dev/null || { apt-get update -qq \
		&& DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver >/dev/null; }

test: setup browser
	$(PY) -m pytest -q -p no:cacheprovider test

bench: setup
	$(PY) bench/run_all.py

clean:
	rm -rf out build install log
