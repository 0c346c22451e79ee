#!/usr/bin/env bash
# Acceptance test of the HTML report in a real browser (docs/report.md#tests):
# writes the demo's report (and one with an Allan deviation), opens both in headless
# Chromium through playwright-core and checks that every chart drew data, that there
# were no console errors and no network requests, and saves screenshots.
# Usage: run.sh STRAPCAL_CLI WORK_DIR NPM_PREFIX. Exit 77 (ctest SKIP) without Chromium or node.
set -euo pipefail
cli=$1 work=$2 npm_prefix=$3
here=$(cd "$(dirname "$0")" && pwd)
source "$here/browser_setup.sh"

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
