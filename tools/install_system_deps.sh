#!/usr/bin/env bash
# System libraries the tests need beyond PyPI: an OpenGL that works without a display (Mesa's
# software EGL) for `hairusd preview --screenshot`. Installs them with apt-get when run as root on
# Debian/Ubuntu; elsewhere it says what is missing and carries on (the preview tests then fail
# with that reason rather than pass silently).
set -u
packages="libegl1 libgl1-mesa-dri"
if dpkg -s $packages >/dev/null 2>&1; then
  exit 0
fi
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
  apt-get update -qq && apt-get install -y -qq --no-install-recommends $packages >/dev/null
  exit $?
fi
echo "install_system_deps: please install $packages (offscreen OpenGL for hairusd preview)" >&2
exit 0
