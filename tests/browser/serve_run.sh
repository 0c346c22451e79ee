#!/usr/bin/env bash
# Acceptance test of strapcal serve in a real browser (docs/field_session.md#tests): a best6 session
# walked through the page with the live simulator (writing into a pseudo-terminal that the server
# reads as a serial device), calibrated, checked against truth and saved; then the same walk killed
# (kill -9) in the fourth position, resumed, and checked against the uninterrupted result.
# Usage: serve_run.sh STRAPCAL_CLI WORK_DIR NPM_PREFIX. Exit 77 (ctest SKIP) without Chromium or node.
set -euo pipefail
cli=$1 work=$2 npm_prefix=$3
here=$(cd "$(dirname "$0")" && pwd)
source "$here/browser_setup.sh"
rm -rf "$work"
mkdir -p "$work"
NODE_PATH="$npm_prefix/node_modules" node "$here/serve_browser_test.js" --chromium "$chromium" --cli "$cli" --work "$work"
