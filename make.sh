#!/bin/sh
# The README's two commands, for any Debian 12 machine, even a bare one without make or a compiler:
#
#     ./make.sh demo    # installs what is missing, builds, runs the main job on the bundled default
#     ./make.sh test    # the same set-up, then every test
#
# When make is missing, scripts/setup.sh installs it together with everything else the build needs
# (Debian packages; as root, or with sudo). Then this runs `make` with the same arguments, so
# `./make.sh X` and `make X` are the same command wherever make is installed.
set -eu
cd "$(dirname "$0")"
if ! command -v make >/dev/null 2>&1; then
  echo "make.sh: make is not installed: installing the build tools first (scripts/setup.sh)"
  bash scripts/setup.sh
fi
exec make "$@"
