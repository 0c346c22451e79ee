#!/usr/bin/env bash
# Installs the build into a temporary prefix and builds a consumer with find_package(strapcal).
set -euo pipefail
build=$1
src=$(cd "$(dirname "$0")" && pwd)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cmake --install "$build" --prefix "$tmp/prefix" >/dev/null
cmake -S "$src" -B "$tmp/build" -DCMAKE_PREFIX_PATH="$tmp/prefix" >/dev/null
cmake --build "$tmp/build" >/dev/null
"$tmp/build/consumer"
# The Python package, when the build made it: importable from the installed prefix alone.
for pkg in "$tmp"/prefix/lib/python3*/dist-packages/strapcal; do
  [[ -d "$pkg" ]] || continue
  PYTHONPATH="$(dirname "$pkg")" PYTHONDONTWRITEBYTECODE=1 /usr/bin/python3 -c \
    "import strapcal, sys; r = strapcal.calibrate(strapcal.simulate(dwell_s=30)); sys.exit(0 if r.converged and strapcal.__file__.startswith('$tmp') else 1)"
done
