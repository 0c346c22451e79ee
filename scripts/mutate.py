#!/usr/bin/python3
"""Mutation testing of strapcal (make mutate; outside CI).

Reads a list of small mutants (tests/mutants.json: file, the exact text to find,
its replacement, the gtest filter that should kill it), copies the source tree
to build-mutate/tree, and for each mutant: applies it to the copy, rebuilds the
needed targets with ccache, runs the tests named by its filter (with the
mutant's optional "env", e.g. {"STRAPCAL_MC_TRIALS": "300"} for a Monte Carlo
test that needs more trials than make test's), restores the file. A mutant is killed when a test fails (or the build fails: "stillborn",
reported apart), survives when every test passes. Prints one line per mutant
and a summary; exit 0 always unless the list itself is bad (exit 2) or the
unmutated tree fails its own tests (exit 1).

Usage: scripts/mutate.py [--only ID[,ID...]] [--jobs N] [--timeout S] [--build-timeout S] [--in-place] [--list]
"""
import argparse
import json
import os
import shutil
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
WORK = os.path.join(ROOT, "build-mutate")
TREE = os.path.join(WORK, "tree")
BUILD = os.path.join(TREE, "build")


def set_work(name):
    global WORK, TREE, BUILD
    WORK = os.path.join(ROOT, name)
    TREE = os.path.join(WORK, "tree")
    BUILD = os.path.join(TREE, "build")


def fail(msg, code=2):
    print("mutate: " + msg, file=sys.stderr)
    sys.exit(code)


def load(path):
    with open(path) as f:
        mutants = json.load(f)
    ids = set()
    for i, m in enumerate(mutants):
        for k in ("id", "file", "find", "replace", "tests", "why"):
            if k not in m:
                fail(f"{path}: mutant {i}: missing \"{k}\"")
        if m["id"] in ids:
            fail(f"{path}: duplicate id {m['id']}")
        env = m.get("env", {})
        if not isinstance(env, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in env.items()):
            fail(f"{path}: mutant {m['id']}: \"env\" must be an object of strings (variable: value)")
        ids.add(m["id"])
        src = os.path.join(ROOT, m["file"])
        if not os.path.exists(src):
            fail(f"{path}: mutant {m['id']}: no file {m['file']}")
        text = open(src).read()
        n = text.count(m["find"])
        want = m.get("occurrence")
        if n == 0:
            fail(f"{path}: mutant {m['id']}: text not found in {m['file']}: {m['find']!r}")
        if n > 1 and want is None:
            fail(f"{path}: mutant {m['id']}: text occurs {n} times in {m['file']}; give \"occurrence\" (1-based)")
        if want is not None and not 1 <= want <= n:
            fail(f"{path}: mutant {m['id']}: occurrence {want} of {n}")
    return mutants


def copy_tree():
    # The working tree as it is (committed or not), without builds and git.
    # A file is copied only when its bytes differ, and then gets the current
    # time: never older than an object built from an earlier copy.
    skip = lambda name: name.startswith("build") or name in (".git", "out", ".cache", "__pycache__")
    os.makedirs(TREE, exist_ok=True)
    wanted = set()
    for dirpath, dirnames, filenames in os.walk(ROOT):
        rel = os.path.relpath(dirpath, ROOT)
        if rel == ".":
            dirnames[:] = [d for d in dirnames if not skip(d)]
        else:
            dirnames[:] = [d for d in dirnames if d not in (".git", "__pycache__")]
        os.makedirs(os.path.join(TREE, rel), exist_ok=True)
        for f in filenames:
            if rel == "." and skip(f):
                continue
            r = os.path.normpath(os.path.join(rel, f))
            wanted.add(r)
            src, dst = os.path.join(ROOT, r), os.path.join(TREE, r)
            if os.path.islink(src):
                continue
            with open(src, "rb") as a:
                data = a.read()
            if os.path.exists(dst):
                with open(dst, "rb") as b:
                    if b.read() == data:
                        continue
            with open(dst, "wb") as b:
                b.write(data)
            shutil.copymode(src, dst)
    for dirpath, dirnames, filenames in os.walk(TREE):
        rel = os.path.relpath(dirpath, TREE)
        if rel == ".":
            dirnames[:] = [d for d in dirnames if not skip(d)]
        for f in filenames:
            r = os.path.normpath(os.path.join(rel, f))
            if not (rel == "." and skip(f)) and r not in wanted:
                os.remove(os.path.join(TREE, r))


def run(cmd, timeout, env=None, log=None):
    t0 = time.time()
    try:
        p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, timeout=timeout, env=env,
                           text=True, errors="replace")
        rc, out = p.returncode, p.stdout
    except subprocess.TimeoutExpired as e:
        rc, out = -9, (e.stdout or "") if isinstance(e.stdout, str) else ""
        out += f"\n(timeout after {timeout} s)"
    if log:
        with open(log, "w") as f:
            f.write(out)
    return rc, out, time.time() - t0


BUILD_TIMEOUT = 3600  # per mutant build (s); --build-timeout
FIRST_BUILD_FACTOR = 4  # a copy's first build compiles everything ccache does not have


def build(jobs, log, first=False):
    timeout = BUILD_TIMEOUT * (FIRST_BUILD_FACTOR if first else 1)
    return run(["cmake", "--build", BUILD, "-j", str(jobs), "--target", "strapcal_cli", "strapcal_tests"], timeout,
               log=log)


def tests(filter_, timeout, log, extra_env=None):
    env = dict(os.environ)
    env.update(extra_env or {})
    tmp = os.path.join(BUILD, "test_tmp")
    shutil.rmtree(tmp, ignore_errors=True)  # never a session left by another mutant
    os.makedirs(tmp)
    env["TMPDIR"] = tmp
    return run([os.path.join(BUILD, "tests", "strapcal_tests"), "--gtest_filter=" + filter_, "--gtest_brief=1"],
               timeout, env=env, log=log)


def main():
    global BUILD_TIMEOUT, TREE, BUILD
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mutants", default=os.path.join(ROOT, "tests", "mutants.json"))
    ap.add_argument("--only", default="", help="comma-separated mutant ids")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--timeout", type=int, default=600, help="per mutant test run (s)")
    ap.add_argument("--build-timeout", type=int, default=BUILD_TIMEOUT,
                    help="per mutant build (s); a copy's first build gets 4 times this")
    ap.add_argument("--list", action="store_true")
    ap.add_argument("--work", default="build-mutate", help="work folder under the tree (build-*): a second one runs in parallel")
    ap.add_argument("--skip-baseline", action="store_true", help="do not run the unmutated tests first")
    ap.add_argument("--in-place", action="store_true",
                    help="mutate the working tree itself and build in build/ (no copy: a copy's tests miss ccache, "
                         "their STRAPCAL_CLI and STRAPCAL_SOURCE_DIR differ); each file is restored after its mutant")
    a = ap.parse_args()
    if not a.work.startswith("build"):
        fail("--work must be a folder name starting with build (it is kept out of the copy)")
    set_work(a.work)
    if a.in_place:
        TREE, BUILD = ROOT, os.path.join(ROOT, "build")
        if not os.path.exists(os.path.join(BUILD, "CMakeCache.txt")):
            fail("--in-place needs a configured build/ (cmake -S . -B build -DCMAKE_BUILD_TYPE=Release)")
    if a.build_timeout <= 0:
        fail("--build-timeout must be > 0 (s)")
    BUILD_TIMEOUT = a.build_timeout
    mutants = load(a.mutants)
    if a.only:
        keep = set(a.only.split(","))
        unknown = keep - {m["id"] for m in mutants}
        if unknown:
            fail("unknown mutant ids: " + ", ".join(sorted(unknown)))
        by_id = {m["id"]: m for m in mutants}
        mutants = [by_id[i] for i in dict.fromkeys(a.only.split(","))]  # in the order given
    if a.list:
        for m in mutants:
            print(f"{m['id']:28s} {m['file']:32s} {m['why']}")
        return 0
    if not a.in_place:
        copy_tree()
    os.makedirs(os.path.join(WORK, "logs"), exist_ok=True)
    if not os.path.exists(os.path.join(BUILD, "CMakeCache.txt")):
        rc, out, _ = run(["cmake", "-S", TREE, "-B", BUILD, "-DCMAKE_BUILD_TYPE=Release",
                          "-DSTRAPCAL_BUILD_BENCH=OFF"], 600)
        if rc != 0:
            fail("configure failed:\n" + out[-3000:], 1)
    log = lambda name: os.path.join(WORK, "logs", name + ".log")
    rc, out, dt = build(a.jobs, log("baseline-build"), first=True)
    if rc != 0:
        fail("the unmutated tree does not build:\n" + out[-3000:], 1)
    if not a.skip_baseline:
        # One run per distinct "env": each mutant's tests as they will run on it.
        groups = {}
        for m in mutants:
            groups.setdefault(tuple(sorted(m.get("env", {}).items())), set()).add(m["tests"])
        dt = 0.0
        for g, (env, filters) in enumerate(sorted(groups.items())):
            name = "baseline-tests" + (f"-{g}" if g else "")
            rc, out, t = tests(":".join(sorted(filters)), 3 * a.timeout, log(name), dict(env))
            dt += t
            if rc != 0:
                fail(f"the unmutated tree fails the mutants' tests (see {log(name)}):\n" + out[-3000:], 1)
        print(f"baseline: the tests of every mutant pass unmutated ({dt:.0f} s)", flush=True)
    results = []
    for m in mutants:
        path = os.path.join(TREE, m["file"])
        original = open(path).read()
        k = m.get("occurrence", 1)
        parts = original.split(m["find"])
        mutated = m["find"].join(parts[:k]) + m["replace"] + m["find"].join(parts[k:])
        try:
            with open(path, "w") as f:
                f.write(mutated)
            rc, out, bt = build(a.jobs, log(m["id"] + "-build"))
            if rc != 0:
                verdict, tt = "stillborn", 0.0
            else:
                rc, out, tt = tests(m["tests"], a.timeout, log(m["id"] + "-tests"), m.get("env"))
                verdict = "killed" if rc != 0 else "SURVIVED"
                if verdict == "killed":
                    failed = [l.split("]", 1)[1].strip().split(" ")[0] for l in out.splitlines()
                              if l.startswith("[  FAILED  ]") and "," not in l and "test" not in l.split("]")[1][:6]]
                    m["killers"] = sorted(set(failed))[:3]
        finally:
            with open(path, "w") as f:
                f.write(original)
            os.utime(path)  # newer than the mutant's object: the next build recompiles it
        results.append((m, verdict))
        extra = (" by " + ", ".join(m.get("killers", []))) if verdict == "killed" else ""
        print(f"{verdict:9s} {m['id']:28s} build {bt:4.0f} s, tests {tt:4.0f} s{extra}", flush=True)
    build(a.jobs, log("restore-build"))
    killed = sum(v == "killed" for _, v in results)
    still = sum(v == "stillborn" for _, v in results)
    viable = len(results) - still
    print(f"\nmutants: {len(results)}, killed {killed} of {viable} viable ({100.0 * killed / max(viable, 1):.0f} %), "
          f"stillborn (did not build) {still}")
    for m, v in results:
        if v == "SURVIVED":
            print(f"  survived: {m['id']} ({m['file']}): {m['why']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
