#!/usr/bin/env bash
# Acceptance test of the HTML report in a real browser (docs/report.md#tests):
# writes the demo's report (and one with an Allan deviation), opens both in headless
# Chromium through playwright-core and checks that every chart drew data, that there
# were no console errors and no network requests, and saves screenshots.
# Usage: run.sh STRAPCAL_CLI WORK_DIR NPM_PREFIX. Exit 77 (ctest SKIP) without Chromium or node.
set -euo pipefail
cli=$1 work=$2 npm_prefix=$3
here=$(cd "$(dirname "$0")" && pwd)
PLAYWRIGHT_CORE_VERSION=1.57.0

chromium=${STRAPCAL_CHROMIUM:-}
if [[ -z "$chromium" ]]; then
  for c in chromium chromium-browser google-chrome; do
    if command -v "$c" >/dev/null; then chromium=$(command -v "$c"); break; fi
  done
fi
if [[ -n "$chromium" && ! -x "$chromium" ]]; then
  echo "SKIPPED: STRAPCAL_CHROMIUM=$chromium is not an executable"
  exit 77
fi
if [[ -z "$chromium" ]]; then
  echo "SKIPPED: no Chromium found (install it with scripts/setup.sh --ci, or set STRAPCAL_CHROMIUM)"
  exit 77
fi
if ! command -v node >/dev/null || ! command -v npm >/dev/null; then
  echo "SKIPPED: node/npm not found (install them with scripts/setup.sh --ci)"
  exit 77
fi
if [[ ! -f "$npm_prefix/node_modules/playwright-core/package.json" ]] ||
   ! grep -q "\"version\": \"$PLAYWRIGHT_CORE_VERSION\"" "$npm_prefix/node_modules/playwright-core/package.json"; then
  echo "browser test: npm install --prefix $npm_prefix playwright-core@$PLAYWRIGHT_CORE_VERSION"
  if ! npm install --prefix "$npm_prefix" --no-audit --no-fund --loglevel=error \
       "playwright-core@$PLAYWRIGHT_CORE_VERSION"; then
    echo "FAILED: could not install playwright-core from the npm registry" >&2
    exit 1
  fi
fi

mkdir -p "$work"
rm -rf "$work/demo"
"$cli" demo --out "$work/demo" > "$work/demo.log"
grep '^report:' "$work/demo.log"
node "$here/static_window.js" "$work/demo/field" "$work/static.csv"
"$cli" allan "$work/static.csv" --channels gx,az --taus 4-per-decade --quiet --force --out "$work/allan.json"
"$cli" report "$work/demo/field-norm-iterative.json" --truth "$work/demo/truth.json" --allan "$work/allan.json" \
  --force --out "$work/allan-report.html"

NODE_PATH="$npm_prefix/node_modules" node "$here/report_browser_test.js" --chromium "$chromium" \
  --page "$work/demo/report.html" --screenshot "$work/demo-report.png" \
  --page "$work/allan-report.html" --screenshot "$work/allan-report.png"
