#!/usr/bin/env bash
# Installs the Debian packages strapcal needs, only those missing, and says which. Works on a bare
# Debian 12 (debootstrap --variant=minbase: no make, no compiler, no sudo, no CA certificates) when
# run as root. Usage: scripts/setup.sh [--ci]   (--ci adds clang-19 for the sanitizer build and
# chromium for the browser test of the HTML report, tests/browser/). node and npm are needed by every
# build: it fetches the uPlot charting library from the npm registry (docs/report.md), over https,
# hence ca-certificates (apt itself checks signatures and needs none for an http mirror).
set -euo pipefail
pkgs=(cmake g++ make ccache pkg-config ca-certificates libeigen3-dev libcli11-dev nlohmann-json3-dev
      libfmt-dev libcpp-httplib-dev libgtest-dev libgmock-dev libbenchmark-dev libfast-float-dev librapidcheck-dev
      python3-numpy python3-dev pybind11-dev python3-pandas python3-pytest python3-matplotlib python3-dask
      python3-distributed)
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
echo "setup: installing missing Debian packages (a few minutes on a bare machine): ${missing[*]}"
SUDO=()
if [[ $(id -u) -ne 0 ]]; then
  if command -v sudo >/dev/null; then SUDO=(sudo); else
    echo "setup: need root or sudo to install: ${missing[*]}; run this as root (su -c ...)" >&2; exit 1; fi
fi
# An https package source needs CA certificates that a bare system does not have yet.
if [[ ! -s /etc/ssl/certs/ca-certificates.crt ]] &&
   grep -rqsE '^[^#]*https://' /etc/apt/sources.list /etc/apt/sources.list.d/; then
  echo "setup: warning: an apt source in /etc/apt uses https:// but no CA certificates are installed;" \
       "apt-get update may fail: use an http:// mirror (apt checks the package signatures itself)" >&2
fi
apt=("${SUDO[@]}" env DEBIAN_FRONTEND=noninteractive apt-get)
if ! "${apt[@]}" update -qq; then
  echo "setup: apt-get update failed (see above): check the network and the sources in /etc/apt" >&2
  exit 1
fi
"${apt[@]}" install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
# apt-get can return 0 after an interruption: check what is really there.
still=()
for p in "${missing[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then still+=("$p"); fi
done
if [[ ${#still[@]} -gt 0 ]]; then
  echo "setup: apt-get did not install: ${still[*]}; run scripts/setup.sh again (see the messages above)" >&2
  exit 1
fi
echo "setup: installed ${missing[*]}"
