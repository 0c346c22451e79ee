#!/usr/bin/env python3
"""Every test that docs/theory.md ties an equation to exists (file and TEST name).

Usage: check_theory_refs.py SOURCE_DIR. Exit 1 naming each missing file or test."""
import os
import re
import sys

root = sys.argv[1]
text = open(os.path.join(root, "docs", "theory.md"), encoding="utf-8").read()
missing = []
for line in text.splitlines():
    if not line.startswith("|"):
        continue
    files = re.findall(r"`([\w/]+_test\.cpp)`", line)
    if not files:
        continue
    sources = ""
    for f in files:
        path = os.path.join(root, "tests", os.path.basename(f))
        if os.path.exists(path):
            sources += open(path, encoding="utf-8").read()
        else:
            missing.append(f"file {f}")
    for name in re.findall(r"`([A-Z]\w*\.[A-Z]\w*)`", line):
        suite, test = name.split(".")
        if not re.search(r"(TEST|TEST_F|TEST_P|RC_GTEST_PROP)\(\s*%s\s*,\s*%s\s*[,)]" % (suite, test), sources):
            missing.append(f"test {name} (in {', '.join(files)})")
for m in missing:
    print(f"docs/theory.md names a missing {m}")
sys.exit(1 if missing else 0)
