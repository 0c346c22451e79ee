# Sourced by the browser tests (run.sh, serve_run.sh) with $npm_prefix set: finds Chromium (sets
# $chromium) or exits 77 (ctest SKIP), and installs playwright-core into $npm_prefix when it is not
# there in the pinned version.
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

