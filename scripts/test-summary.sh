#!/bin/sh
# Prints how many tests ran, failed and were skipped, and why each skipped test was skipped,
# from the JUnit file that `ctest --output-junit FILE` writes (`make test` calls this).
# The reason is the test's own "SKIPPED: ..." line (shell tests, exit 77) or the message of
# GTEST_SKIP(); without one, ctest's note. Usage: scripts/test-summary.sh FILE.xml
set -eu
file=${1:?usage: test-summary.sh CTEST_JUNIT.xml}
if [ ! -f "$file" ]; then
  echo "tests: no results ($file is missing: ctest did not run)"
  exit 0
fi
awk '
function unescape(s) {
  gsub(/&lt;/, "<", s); gsub(/&gt;/, ">", s); gsub(/&quot;/, "\"", s); gsub(/&apos;/, "\047", s)
  gsub(/&amp;/, "\\&", s)
  return s
}
function attr(line, name,   m) {
  if (match(line, name "=\"[^\"]*\"")) return unescape(substr(line, RSTART + length(name) + 2, RLENGTH - length(name) - 3))
  return ""
}
function flush() {
  if (name != "" && skipped && note ~ /^Unable to find/) {  # ctest counts this as a failure
    n_fail++; skipped = 0
  }
  if (name != "" && skipped) {
    n_skip++
    why = reason != "" ? reason : note
    list = list sprintf("  %s: %s\n", name, why)
  }
  name = ""; skipped = 0; reason = ""; note = ""; after_skip = 0
}
/<testcase / {
  flush()
  name = attr($0, "name"); n_all++
  status = attr($0, "status")
  if (status == "fail") n_fail++
}
/<skipped/ { skipped = 1; note = attr($0, "message") }
/<failure/ { if (status != "fail") n_fail++ }
{
  line = unescape($0)
  sub(/^[ \t]*<system-out>/, "", line)
  if (reason == "" && after_skip && line !~ /^\[/) { reason = line; after_skip = 0 }
  if (reason == "" && match(line, /SKIPPED: .*/)) reason = substr(line, RSTART + 9)
  if (line ~ /: Skipped$/) after_skip = 1
}
END {
  flush()
  printf "tests: %d in all, %d passed, %d failed, %d skipped\n", n_all, n_all - n_fail - n_skip, n_fail, n_skip
  printf "%s", list
}' "$file"
