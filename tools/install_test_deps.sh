#!/usr/bin/env bash
# What the tests need beyond `pip install '.[test]'`, installed where this machine allows:
#  1. an OpenGL that works without a display (Mesa's software EGL) for `hairusd preview
#     --screenshot`: apt-get as root on Debian/Ubuntu, else it names the packages;
#  2. Blender as a Python module (PyPI bpy 5.0.1, Python 3.11, numpy < 2) in its own cached venv
#     for the round-trip tests (tools/blender_env.py); without it those tests skip and say why.
# It never fails: a missing piece shows up in the tests with its reason.
set -u
cd "$(dirname "$0")/.."
packages="libegl1 libgl1-mesa-dri"
if ! dpkg -s $packages >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    apt-get update -qq && apt-get install -y -qq --no-install-recommends $packages >/dev/null \
      || echo "install_test_deps: apt-get could not install $packages" >&2
  else
    echo "install_test_deps: please install $packages (offscreen OpenGL for hairusd preview)" >&2
  fi
fi
python3 tools/blender_env.py --system-libs \
  || echo "install_test_deps: no bpy; the Blender round-trip tests will skip" >&2
exit 0
