#!/usr/bin/env bash
# Installs the Debian packages strapcal needs, only those missing, and says which.
# Usage: scripts/setup.sh [--ci]   (--ci adds clang-19 for the sanitizer build and chromium for the
# browser test of the HTML report, tests/browser/). node and npm are needed by every build: it fetches
# the uPlot charting library from the npm registry (docs/report.md).
set -euo pipefail
pkgs=(cmake g++ make ccache pkg-config libeigen3-dev libcli11-dev nlohmann-json3-dev libfmt-dev
      libgtest-dev libgmock-dev libbenchmark-dev libfast-float-dev librapidcheck-dev python3-numpy)
# Packages wanted only when their command is missing: node and npm may come from elsewhere
# (e.g. a nodesource nodejs that bundles npm and conflicts with Debian's npm package).
cmds=(node:nodejs npm:npm)
if [[ "${1:-}" == "--ci" ]]; then
  pkgs+=(clang-19 libclang-rt-19-dev)
  cmds+=(chromium:chromium)
fi
missing=()
for p in "${pkgs[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
for c in "${cmds[@]}"; do
  if ! command -v "${c%%:*}" >/dev/null 2>&1; then
    missing+=("${c#*:}")
  else
    pkgs+=("${c#*:}")
  fi
done
if [[ ${#missing[@]} -eq 0 ]]; then
  echo "setup: all ${#pkgs[@]} Debian packages present"
  exit 0
fi
echo "setup: installing missing Debian packages: ${missing[*]}"
SUDO=""
if [[ $(id -u) -ne 0 ]]; then
  if command -v sudo >/dev/null; then SUDO="sudo"; else
    echo "setup: need root or sudo to install: ${missing[*]}" >&2; exit 1; fi
fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
echo "setup: installed ${missing[*]}"
