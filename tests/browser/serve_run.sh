#!/usr/bin/env bash
# Acceptance test of strapcal serve in a real browser (docs/field_session.md#tests): a best6 session
# walked through the page with the live simulator (writing into a pseudo-terminal that the server
# reads as a serial device), calibrated, checked against truth and saved; then the same walk killed
# (kill -9) in the fourth position, resumed, and checked against the uninterrupted result.
# Usage: serve_run.sh STRAPCAL_CLI WORK_DIR NPM_PREFIX. Exit 77 (ctest SKIP) without Chromium or node.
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
if [[ -z "$chromium" || ! -x "$chromium" ]]; then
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
rm -rf "$work"
mkdir -p "$work"
NODE_PATH="$npm_prefix/node_modules" node "$here/serve_browser_test.js" --chromium "$chromium" --cli "$cli" --work "$work"
