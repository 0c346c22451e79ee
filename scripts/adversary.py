#!/usr/bin/env python3
"""Hostile-input sweep of the strapcal CLI (issue 18): runs several hundred bad or odd inputs against
every subcommand and counts what a user must never see:

  internal  exit 3 ("internal error") or death by a signal
  hang      no exit within the timeout (default 20 s)
  silent    exit 0 where the input is bad, or exit 0 with an unusable output (NaN/Inf, header only)
  destroyed an input file changed, or an output the command was told to keep
  leftover  a temporary file (*.tmp.*) left behind
  message   stderr with raw control bytes, a JSON library's text, a line longer than 1000 bytes, or no
            "strapcal <command>:" first line on failure

    scripts/adversary.py [--cli build/strapcal] [--timeout 20] [--only SUBSTRING] [-v]

Needs only the Python standard library. Runs in a scratch folder under $TMPDIR; some cases run as the
user `nobody` (permission denied) when started as root. Prints one line per finding and the counts per
class; exit status 0 always (it is a measurement, not a test: the catalogue and the gtests are the tests).
"""
import argparse
import hashlib
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time

ARGS = None
FINDINGS = []
SEEN = set()
COUNTS = {}
RUNS = 0


def sh(cli, args, cwd, timeout=60):
    r = subprocess.run([cli] + args, cwd=cwd, capture_output=True, timeout=timeout)
    if r.returncode != 0:
        sys.exit("fixture command failed: strapcal %s\n%s" % (" ".join(args), r.stderr.decode(errors="replace")))


def limits():
    resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))
    resource.setrlimit(resource.RLIMIT_FSIZE, (1 << 30, 1 << 30))
    os.setsid()


def as_nobody():
    limits()
    os.setgid(65534)
    os.setuid(65534)


def digest(path):
    if os.path.islink(path) and not os.path.exists(path):
        return "dangling->" + os.readlink(path)
    if os.path.isdir(path):
        return "dir"
    if not os.path.exists(path):
        return None
    if not os.path.isfile(path):  # a FIFO or a device: reading it would consume it
        return "special"
    with open(path, "rb") as f:
        return hashlib.sha1(f.read()).hexdigest()


def unusable(path):
    """Why an output file cannot be used, or None."""
    if not os.path.isfile(path):
        return None
    with open(path, "rb") as f:
        data = f.read(50_000_000)
    text = data.decode("utf-8", errors="replace")
    if len(data) == 0:
        return "empty"
    if path.endswith(".csv"):
        lines = [l for l in text.splitlines() if l.strip()]
        if len(lines) <= 1:
            return "header only"
        for l in lines[1:200] + lines[-200:]:
            for v in l.split(","):
                if v.strip().lower() in ("nan", "inf", "-inf", "+inf", "-nan"):
                    return "non-finite value in a row"
    if path.endswith(".json"):
        try:
            j = json.loads(text)
        except ValueError:
            return "not JSON"
        bad = []

        def walk(x, where):
            if isinstance(x, dict):
                for k, v in x.items():
                    walk(v, where + "." + k)
            elif isinstance(x, list):
                for i, v in enumerate(x):
                    walk(v, where)
            elif isinstance(x, str) and x in ("nan", "inf", "-inf") and not where.endswith("_sd"):
                bad.append(where)
            elif isinstance(x, float) and x != x:
                bad.append(where)

        for key in ("gyro", "accel"):
            if isinstance(j, dict) and isinstance(j.get(key), dict):
                for f in ("scale_factor", "bias", "misalignment", "second_order"):
                    walk(j[key].get(f), key + "." + f)
        if isinstance(j, dict) and j.get("format") == "strapcal-session" and not j.get("positions") and not j.get(
                "rotations"):
            return "session without positions or rotations"
        if bad:
            return "non-finite " + bad[0]
    return None


def check_message(err, rc, sub):
    text = err.decode("utf-8", errors="replace")
    for b in err:
        if b < 0x20 and b not in (0x0a, 0x09) or b == 0x7f:
            return "raw control byte 0x%02x" % b
    for needle in ("json.exception", "[json.", "what():", "basic_string", "filesystem error", "std::"):
        if needle in text:
            return "library text %r" % needle
    for line in text.splitlines():
        if len(line) > 1000:
            return "a line of %d bytes" % len(line)
    if rc not in (0, None) and rc < 128 and not text.startswith("strapcal"):
        return "first line does not name the command"
    return None


class Case:
    def __init__(self, name, klass, args, expect="fail", setup=None, outputs=(), keep=(), nobody=False,
                 stdin=None, check=None):
        self.name, self.klass, self.args, self.expect = name, klass, args, expect
        self.setup, self.outputs, self.keep, self.nobody, self.stdin, self.check = (
            setup, list(outputs), list(keep), nobody, stdin, check)


def finding(case, kind, detail):
    if (case.name, kind) in SEEN:  # one finding of each kind per case
        return
    SEEN.add((case.name, kind))
    FINDINGS.append((case.klass, kind, case.name, detail))
    COUNTS.setdefault(kind, 0)
    COUNTS[kind] += 1
    COUNTS.setdefault((case.klass, kind), 0)
    COUNTS[(case.klass, kind)] += 1
    if ARGS.verbose:
        print("  %-9s %-34s %s" % (kind, case.name, detail))


def run(case, base, scratch):
    global RUNS
    d = os.path.join(scratch, "c")
    shutil.rmtree(d, ignore_errors=True)
    shutil.copytree(base, d, symlinks=True)
    if case.setup:
        case.setup(d)
    if case.nobody:
        subprocess.run(["chown", "-R", "65534:65534", d])
    args = [a.replace("{d}", d) for a in case.args]
    watch = set(case.keep)
    for a in args:  # every existing file named on the command line (and a session's files) is an input
        if a.startswith(d):
            rel = os.path.relpath(a, d)
            if os.path.isdir(a):
                for f in os.listdir(a):
                    watch.add(os.path.join(rel, f))
            else:
                watch.add(rel)
    outs = set(case.outputs)
    watch = {w for w in watch if w not in outs and os.path.exists(os.path.join(d, w))}
    before = {w: digest(os.path.join(d, w)) for w in watch}
    RUNS += 1
    t0 = time.time()
    try:
        p = subprocess.Popen([ARGS.cli] + args, cwd=d, stdin=subprocess.PIPE if case.stdin is not None else subprocess.DEVNULL,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             preexec_fn=as_nobody if (case.nobody and os.getuid() == 0) else limits)
        out, err = p.communicate(input=case.stdin, timeout=ARGS.timeout)
        rc = p.returncode
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        p.communicate()
        finding(case, "hang", "no exit in %g s" % ARGS.timeout)
        return
    sub = case.args[0]
    first = err.decode("utf-8", errors="replace").split("\n")[0][:200]
    if rc < 0:
        finding(case, "internal", "killed by signal %d: %s" % (-rc, first))
    elif rc == 3 or b"internal error" in err:
        finding(case, "internal", first)
    elif rc == 0 and case.expect == "fail":
        finding(case, "silent", "exit 0 on bad input")
    if rc == 0:
        for o in outs:
            why = unusable(os.path.join(d, o))
            if why:
                finding(case, "silent", "%s: %s" % (o, why))
                break
    if case.expect == "ok" and rc != 0:
        finding(case, "refused", "exit %d on usable input: %s" % (rc, first))
    for w, h in before.items():
        if digest(os.path.join(d, w)) != h:
            finding(case, "destroyed", w)
            break
    for root, dirs, files in os.walk(d):
        if any(".tmp." in f for f in files):
            finding(case, "leftover", os.path.relpath(root, d))
            break
    m = check_message(err, rc, sub)
    if m:
        finding(case, "message", "%s: %s" % (m, first[:120]))
    if case.check:
        why = case.check(d, rc, out, err)
        if why:
            finding(case, "silent", why)


# ---------------------------------------------------------------- fixtures

def build_base(cli, base):
    os.makedirs(base)
    sh(cli, ["simulate", "--procedure", "best6", "--dwell", "5", "--rate", "20", "-q", "--out", "s"], base)
    sh(cli, ["calibrate", "s", "--method", "norm-lm", "-q", "--out", "r.json"], base)
    sh(cli, ["apply", "-c", "r.json", "s/imu.csv", "-q", "--out", "si.csv"], base)
    sh(cli, ["allan", "si.csv", "--quiet", "--out", "a.json"], base)
    sh(cli, ["simulate", "--procedure", "hand-sequence", "--imu", "mems", "--rate", "50", "-q", "--out", "hs"], base)
    sh(cli, ["simulate", "--procedure", "rate", "--turns", "1", "--dwell", "5", "--rate", "20", "-q", "--out", "rt"], base)
    with open(os.path.join(base, "s", "session.json")) as f:
        ses = json.load(f)
    with open(os.path.join(base, "u.json"), "w") as f:  # a hand session for s/imu.csv
        json.dump({"format": "strapcal-session", "version": 1, "site": ses["site"], "nominal": ses["nominal"],
                   "positions": [{"label": p["label"], "start_s": p["start_s"], "end_s": p["end_s"]}
                                 for p in ses["positions"]]}, f)
    with open(os.path.join(base, "prior.json"), "w") as f:
        json.dump(ses["nominal"], f)


def read(d, rel):
    with open(os.path.join(d, rel), "rb") as f:
        return f.read()


def write(d, rel, data):
    p = os.path.join(d, rel)
    os.makedirs(os.path.dirname(p), exist_ok=True)
    if os.path.islink(p):
        os.unlink(p)
    with open(p, "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())


def jload(d, rel):
    return json.loads(read(d, rel))


def jwrite(d, rel, j):
    write(d, rel, json.dumps(j))


# ---------------------------------------------------------------- cases

def recording_variants():
    """name -> function(original csv bytes) -> new bytes, and the expectation."""
    def lines(b):
        return b.decode().splitlines()

    def join(ls):
        return ("\n".join(ls) + "\n").encode()

    def set_field(b, row, col, value):
        ls = lines(b)
        f = ls[row].split(",")
        f[col] = value
        ls[row] = ",".join(f)
        return join(ls)

    def time_shift(b, f):
        ls = lines(b)
        out = [ls[0]]
        for l in ls[1:]:
            x = l.split(",")
            x[0] = f(float(x[0]))
            out.append(",".join(x))
        return join(out)

    return [
        ("empty", lambda b: b"", "fail"),
        ("header-only", lambda b: join(lines(b)[:1]), "fail"),
        ("two-rows", lambda b: join(lines(b)[:3]), "fail"),
        ("binary", lambda b: bytes(range(256)) * 40, "fail"),
        ("nul-bytes", lambda b: b.replace(b",", b"\0,", 50), "fail"),
        ("nan", lambda b: set_field(b, 5, 2, "nan"), "fail"),
        ("inf", lambda b: set_field(b, 5, 6, "-inf"), "fail"),
        ("huge-value", lambda b: set_field(b, 5, 3, "1e308"), "fail"),
        ("overflow-value", lambda b: set_field(b, 5, 3, "1e400"), "fail"),
        ("subnormal", lambda b: set_field(b, 5, 3, "4e-320"), "any"),
        ("time-back", lambda b: join(lines(b)[:4] + lines(b)[2:3] + lines(b)[4:]), "fail"),
        ("time-dup", lambda b: join(lines(b)[:4] + lines(b)[3:]), "fail"),
        ("time-constant", lambda b: time_shift(b, lambda t: "1"), "fail"),
        ("time-1e300", lambda b: time_shift(b, lambda t: repr(1e300 + t * 1e290)), "fail"),
        ("time-jump", lambda b: join(lines(b)[:100] + [",".join(["1e9"] + lines(b)[100].split(",")[1:])]), "fail"),
        ("time-negative", lambda b: time_shift(b, lambda t: repr(t - 1e6)), "any"),
        ("time-ms-looks-s", lambda b: time_shift(b, lambda t: repr(t * 1000)), "any"),
        ("extra-column", lambda b: join([l + ",7" for l in lines(b)]), "any"),
        ("missing-column", lambda b: join([",".join(l.split(",")[:6]) for l in lines(b)]), "fail"),
        ("text-column", lambda b: join([lines(b)[0] + ",note"] + [l + ",abc" for l in lines(b)[1:]]), "any"),
        ("crlf", lambda b: b.replace(b"\n", b"\r\n"), "any"),
        ("bom", lambda b: b"\xef\xbb\xbf" + b, "any"),
        ("ctrl-header", lambda b: b"t,g\x1b[31mx,gy,gz,ax,ay,az\n" + b.split(b"\n", 1)[1], "fail"),
        ("long-header", lambda b: (",".join(["x" * 100000] * 7) + "\n").encode() + b.split(b"\n", 1)[1], "fail"),
        ("line-10MB", lambda b: b + b"1" * 10_000_000, "fail"),
        ("no-newline-20MB", lambda b: b"t" * 20_000_000, "fail"),
        ("comma-in-quotes", lambda b: b.replace(b"\n", b"\n\"1,2\",", 1), "fail"),
        ("half-line", lambda b: b[: len(b) // 2 + 7], "fail"),
        ("all-zero", lambda b: join(lines(b)[:1] + [",".join([x.split(",")[0]] + ["0"] * 6) for x in lines(b)[1:]]), "fail"),
        ("1-field", lambda b: b"1\n2\n3\n", "fail"),
        ("deep-quotes", lambda b: b'"' * 100000 + b"\n", "fail"),
        ("time-gap", lambda b: join(lines(b)[:100] + [",".join([repr(float(l.split(",")[0]) + 5000.0)] + l.split(",")[1:])
                                                     for l in lines(b)[100:]]), "fail"),
        ("value-1e16", lambda b: set_field(b, 5, 3, "1e16"), "fail"),
    ]


def cases(base):
    cs = []
    variants = recording_variants()
    # Class 1/8: bad recordings through every reader of recordings.
    for name, mut, expect in variants:
        def set_rec(d, mut=mut):
            write(d, "v.csv", mut(read(d, "s/imu.csv")))

        def set_si(d, mut=mut):
            write(d, "v.csv", mut(read(d, "si.csv")))

        def set_sess(d, mut=mut):
            write(d, "s/imu.csv", mut(read(d, "s/imu.csv")))

        def set_hs(d, mut=mut):
            write(d, "v.csv", mut(read(d, "hs/imu.csv")))

        cs.append(Case("allan-" + name, "1-read", ["allan", "{d}/v.csv", "--quiet", "--out", "{d}/o.json"], expect,
                       set_si, ["o.json"]))
        cs.append(Case("detect-" + name, "1-read", ["detect", "{d}/v.csv", "-q", "--out", "{d}/o.json"], expect, set_hs,
                       ["o.json"]))
        cs.append(Case("calrec-" + name, "1-read", ["calibrate", "{d}/v.csv", "--method", "norm-lm", "--gravity", "9.8",
                                                    "-q", "--out", "{d}/o.json"], expect, set_hs, ["o.json"]))
        cs.append(Case("apply-" + name, "1-read", ["apply", "-c", "{d}/r.json", "{d}/v.csv", "-q", "--out", "{d}/o.csv"],
                       expect, set_rec, ["o.csv"]))
        cs.append(Case("calses-" + name, "1-read", ["calibrate", "{d}/s", "--method", "norm-lm", "-q", "--out",
                                                    "{d}/o.json"], expect, set_sess, ["o.json"]))
        cs.append(Case("report-" + name, "1-read", ["report", "{d}/r.json", "--session", "{d}/s", "-q", "--out",
                                                    "{d}/o.html"], expect if expect != "fail" else "fail", set_sess,
                       ["o.html"]))
    # Devices and endless inputs.
    for dev in ("/dev/zero", "/dev/urandom", "/dev/null", "/dev/stdin"):
        cs.append(Case("allan" + dev.replace("/", "-"), "1-read", ["allan", dev, "--quiet", "--out", "{d}/o.json"],
                       stdin=b"" if dev == "/dev/stdin" else None))
        cs.append(Case("allan-skip" + dev.replace("/", "-"), "1-read",
                       ["allan", dev, "--skip-bad-lines", "--quiet", "--out", "{d}/o.json"]))
        cs.append(Case("detect" + dev.replace("/", "-"), "1-read", ["detect", dev, "-q", "--out", "{d}/o.json"]))
        cs.append(Case("calprior" + dev.replace("/", "-"), "1-read",
                       ["calibrate", "{d}/s", "--method", "norm-lm", "--prior", dev, "-q", "--out", "{d}/o.json"]))
        cs.append(Case("applycal" + dev.replace("/", "-"), "1-read",
                       ["apply", "-c", dev, "{d}/s/imu.csv", "-q", "--out", "{d}/o.csv"]))
        cs.append(Case("simimu" + dev.replace("/", "-"), "1-read",
                       ["simulate", "--imu", dev, "--dwell", "5", "--rate", "20", "-q", "--out", "{d}/n"]))
    # JSON of a megabyte and more, nested deep.
    for name, text in [("deep-array", "[" * 1_000_000 + "]" * 1_000_000), ("deep-object", '{"a":' * 200000 + "1" + "}" * 200000),
                       ("big-string", '{"gyro": "' + "x" * 30_000_000 + '"}'), ("many-keys", "{" + ",".join('"k%d":1' % i for i in range(2_000_000)) + "}"),
                       ("nul", "\0\0\0"), ("utf16", "\xff\xfe{\0}\0")]:
        for what, args in [("prior", ["calibrate", "{d}/s", "--method", "norm-lm", "--prior", "{d}/x.json", "-q", "--out", "{d}/o.json"]),
                           ("session", ["calibrate", "{d}/s/imu.csv", "--session", "{d}/x.json", "--method", "norm-lm", "-q", "--out", "{d}/o.json"]),
                           ("calibration", ["apply", "-c", "{d}/x.json", "{d}/s/imu.csv", "-q", "--out", "{d}/o.csv"]),
                           ("procedure", ["simulate", "--procedure", "{d}/x.json", "-q", "--out", "{d}/n"]),
                           ("allan", ["report", "{d}/r.json", "--allan", "{d}/x.json", "-q", "--out", "{d}/o.html"])]:
            cs.append(Case("json-%s-%s" % (what, name), "1-read", args, "fail",
                           lambda d, text=text: write(d, "x.json", text), ["o.json", "o.csv", "o.html"]))
    # Simulate sizes.
    for name, extra in [("dwell-1e12", ["--dwell", "1e12"]), ("dwell-inf", ["--dwell", "inf"]), ("dwell-nan", ["--dwell", "nan"]),
                        ("dwell-0", ["--dwell", "0"]), ("dwell-neg", ["--dwell", "-5"]), ("rate-1e-9", ["--rate", "1e-9"]),
                        ("rate-0.01", ["--rate", "0.01"]), ("rate-1e9", ["--rate", "1e9"]), ("rate-inf", ["--rate", "inf"]),
                        ("turns-1e9", ["--procedure", "rate", "--turns", "1e9"]), ("turns-0", ["--procedure", "rate", "--turns", "0"]),
                        ("turns-neg", ["--procedure", "rate", "--turns", "-1"]), ("turns-nan", ["--procedure", "rate", "--turns", "nan"]),
                        ("turnrate-0", ["--procedure", "rate", "--turn-rate-deg-s", "0"]),
                        ("turnrate-tiny", ["--procedure", "rate", "--turn-rate-deg-s", "1e-300"]),
                        ("turnrate-huge", ["--procedure", "rate", "--turn-rate-deg-s", "1e12"]),
                        ("lat-91", ["--latitude", "91"]), ("lat-nan", ["--latitude", "nan"]), ("height-1e12", ["--height", "1e12"]),
                        ("gravity-0", ["--gravity", "0"]), ("gravity-1e300", ["--gravity", "1e300"]),
                        ("placement-1e9", ["--placement-error-deg", "1e9"]), ("seed-neg", ["--seed", "-1"]),
                        ("seed-huge", ["--seed", "99999999999999999999999"]), ("dwell-3e5-x-1e5", ["--dwell", "3e5", "--rate", "1e5"])]:
        base_args = ["simulate", "--dwell", "5", "--rate", "20", "-q", "--out", "{d}/n"]
        if "--dwell" in extra:
            base_args = ["simulate", "--rate", "20", "-q", "--out", "{d}/n"]
        if "--rate" in extra:
            base_args = [a for a in base_args if a not in ("--rate", "20")]
        cs.append(Case("simulate-" + name, "1-size", base_args + extra, "fail", outputs=["n/imu.csv", "n/session.json"]))
    # Class 2: the file system.
    long = "x" * 300
    fs_cases = [
        ("long-name-out", ["allan", "{d}/si.csv", "--quiet", "--out", "{d}/" + long + ".json"], None),
        ("long-name-in", ["allan", "{d}/" + long + ".csv", "--quiet", "--out", "{d}/o.json"], None),
        ("long-path-out", ["calibrate", "{d}/s", "--method", "norm-lm", "-q", "--out", "{d}/" + "/".join(["y" * 200] * 25) + "/o.json"], None),
        ("loop-in", ["allan", "{d}/loop", "--quiet", "--out", "{d}/o.json"], lambda d: os.symlink("loop", os.path.join(d, "loop"))),
        ("loop-out", ["allan", "{d}/si.csv", "--quiet", "--out", "{d}/loop"], lambda d: os.symlink("loop", os.path.join(d, "loop"))),
        ("loop-session", ["calibrate", "{d}/loop", "--method", "norm-lm", "-q", "--out", "{d}/o.json"], lambda d: os.symlink("loop", os.path.join(d, "loop"))),
        ("dir-as-recording", ["allan", "{d}/s", "--quiet", "--out", "{d}/o.json"], None),
        ("dir-as-prior", ["calibrate", "{d}/s", "--method", "norm-lm", "--prior", "{d}/s", "-q", "--out", "{d}/o.json"], None),
        ("dir-as-calibration", ["apply", "-c", "{d}/s", "{d}/s/imu.csv", "-q", "--out", "{d}/o.csv"], None),
        ("dir-as-truth", ["compare", "{d}/r.json", "--truth", "{d}/s", "-q"], None),
        ("dir-as-imu", ["simulate", "--imu", "{d}/s", "--dwell", "5", "--rate", "20", "-q", "--out", "{d}/n"], None),
        ("dir-as-procedure", ["simulate", "--procedure", "{d}/s", "--dwell", "5", "--rate", "20", "-q", "--out", "{d}/n"], None),
        ("dir-as-allan", ["report", "{d}/r.json", "--allan", "{d}/s", "-q", "--out", "{d}/o.html"], None),
        ("dir-as-result", ["report", "{d}/s", "-q", "--out", "{d}/o.html"], None),
        ("dir-as-compare-result", ["compare", "{d}/s", "-q"], None),
        ("dir-as-out", ["allan", "{d}/si.csv", "--quiet", "--force", "--out", "{d}/s"], None),
        ("dir-as-apply-out", ["apply", "-c", "{d}/r.json", "{d}/s/imu.csv", "-q", "--force", "--out", "{d}/s"], None),
        ("dir-as-report-out", ["report", "{d}/r.json", "-q", "--force", "--out", "{d}/s"], None),
        ("file-as-demo-out", ["demo", "--out", "{d}/r.json"], None),
        ("file-as-simulate-out", ["simulate", "--dwell", "5", "--rate", "20", "-q", "--out", "{d}/r.json"], None),
        ("file-in-out-path", ["allan", "{d}/si.csv", "--quiet", "--out", "{d}/r.json/o.json"], None),
        ("missing-dir-out", ["allan", "{d}/si.csv", "--quiet", "--out", "{d}/no/such/o.json"], None),
        ("missing-recording", ["allan", "{d}/nothing.csv", "--quiet", "--out", "{d}/o.json"], None),
        ("missing-calibration", ["apply", "-c", "{d}/nothing.json", "{d}/s/imu.csv", "-q", "--out", "{d}/o.csv"], None),
        ("missing-session-recording", ["calibrate", "{d}/s", "--method", "norm-lm", "-q", "--out", "{d}/o.json"],
         lambda d: os.unlink(os.path.join(d, "s/imu.csv"))),
        ("dangling-in", ["allan", "{d}/dang", "--quiet", "--out", "{d}/o.json"], lambda d: os.symlink("nowhere", os.path.join(d, "dang"))),
        ("empty-name-out", ["allan", "{d}/si.csv", "--quiet", "--out", ""], None),
        ("dot-out", ["allan", "{d}/si.csv", "--quiet", "--force", "--out", "{d}/."], None),
        ("fifo-in-ok", ["allan", "{d}/fifo", "--quiet", "--out", "{d}/o.json"], "fifo"),
        ("dev-null-out", ["allan", "{d}/si.csv", "--quiet", "--force", "--out", "/dev/null"], None),
        ("dev-full-out", ["allan", "{d}/si.csv", "--quiet", "--force", "--out", "/dev/full"], None),
        ("stdout-out", ["allan", "{d}/si.csv", "--quiet", "--force", "--out", "/dev/stdout"], None),
        ("proc-out", ["allan", "{d}/si.csv", "--quiet", "--force", "--out", "/proc/self/status"], None),
    ]
    for name, args, setup in fs_cases:
        expect = "fail"
        if setup == "fifo":
            expect = "any"

            def setup(d):
                os.mkfifo(os.path.join(d, "fifo"))
                subprocess.Popen("cat %s/si.csv > %s/fifo" % (d, d), shell=True)
        # An output outside the scratch folder (/dev, /proc) runs as nobody: a strapcal that renames over
        # /dev/null must not destroy the machine's /dev/null while it is measured.
        system = any(a.startswith(("/dev/", "/proc/")) for a in args)
        cs.append(Case("fs-" + name, "2-fs", args, expect, setup, ["o.json", "o.csv", "o.html"],
                       keep=["r.json", "s/imu.csv", "s/session.json"], nobody=system))
    # Permission denied (as nobody).
    for name, args, path, mode in [
        ("unreadable-recording", ["allan", "{d}/si.csv", "--quiet", "--out", "{d}/o.json"], "si.csv", 0),
        ("unreadable-session", ["calibrate", "{d}/s", "--method", "norm-lm", "-q", "--out", "{d}/o.json"], "s/session.json", 0),
        ("unreadable-imu", ["calibrate", "{d}/s", "--method", "norm-lm", "-q", "--out", "{d}/o.json"], "s/imu.csv", 0),
        ("unreadable-prior", ["calibrate", "{d}/s", "--method", "norm-lm", "--prior", "{d}/prior.json", "-q", "--out", "{d}/o.json"], "prior.json", 0),
        ("unreadable-calibration", ["apply", "-c", "{d}/r.json", "{d}/s/imu.csv", "-q", "--out", "{d}/o.csv"], "r.json", 0),
        ("unwritable-dir", ["allan", "{d}/si.csv", "--quiet", "--out", "{d}/ro/o.json"], "ro", 0o555),
        ("unwritable-simulate", ["simulate", "--dwell", "5", "--rate", "20", "-q", "--out", "{d}/ro/n"], "ro", 0o555),
        ("unwritable-demo", ["demo", "--out", "{d}/ro/demo"], "ro", 0o555),
        ("unsearchable-dir", ["allan", "{d}/nx/si.csv", "--quiet", "--out", "{d}/o.json"], "nx", 0o600),
        ("unwritable-existing-force", ["allan", "{d}/si.csv", "--quiet", "--force", "--out", "{d}/ro/a.json"], "ro", 0o555),
    ]:
        def setup(d, path=path, mode=mode):
            if path in ("ro", "nx"):
                os.makedirs(os.path.join(d, path))
                shutil.copy(os.path.join(d, "si.csv"), os.path.join(d, path, "si.csv"))
                shutil.copy(os.path.join(d, "a.json"), os.path.join(d, path, "a.json"))
            subprocess.run(["chown", "-R", "65534:65534", d])
            os.chmod(os.path.join(d, path), mode)
        cs.append(Case("perm-" + name, "2-fs", args, "fail", setup, ["o.json", "o.csv"], nobody=True))
    # Class 3: parameter files.
    def cal_mut(f):
        def setup(d):
            j = jload(d, "r.json")
            f(j)
            jwrite(d, "x.json", j)
        return setup

    def s0(j): j["accel"]["scale_factor"][0] = 0
    def snan(j): j["accel"]["scale_factor"][1] = "nan"
    def sinf(j): j["gyro"]["bias"][2] = "inf"
    def s300(j): j["accel"]["scale_factor"][2] = 1e300
    def stiny(j): j["accel"]["scale_factor"][2] = 1e-300
    def bias300(j): j["accel"]["bias"][2] = 1e300
    def sing(j): j["accel"]["misalignment"] = [[-1, 0, 0], [0, -1, 0], [0, 0, -1]]
    def sing2(j): j["accel"]["misalignment"] = [[0, 1, 1], [1, 0, 1], [1, 1, 0]]
    def misnan(j): j["accel"]["misalignment"] = [[0, "nan", 0], [0, 0, 0], [0, 0, 0]]
    def k2(j): j["accel"]["second_order"] = [0.5, 0.5, 0.5]
    def k2neg(j): j["accel"]["second_order"] = [-0.5, 0, 0]
    def sdneg(j): j["accel"]["scale_factor_sd"][0] = -1
    def sdnan(j): j["accel"]["bias_sd"][0] = "nan"
    def notrun(j): j["status"] = "not-run"; j["accel"]["status"] = "not-run"
    def failed(j): j["status"] = "failed"; j["accel"]["status"] = "failed"
    def v2(j): j["version"] = 2
    def nogyro(j): del j["gyro"]
    def flip(j): j["accel"]["scale_factor"] = [-x for x in j["accel"]["scale_factor"]]
    def ctrl(j): j["method"] = "norm\x1b[2J\x07"
    def label(j): j["accel"]["residuals"][0]["label"] = "\x1b]0;owned\x07" + "L" * 100000
    def cov(j): j["accel"]["covariance"] = [[1, 2], [3]]
    def ints(j): j["accel"]["iterations"] = 1e30
    def site(j): j["site"]["latitude_deg"] = 1000
    def grav(j): j["site"]["gravity_mps2"] = -9.8
    def strnum(j): j["accel"]["bias"][0] = "12"
    def arr2(j): j["accel"]["bias"] = [1, 2]
    muts = [("k0", s0, "fail"), ("knan", snan, "fail"), ("binf", sinf, "fail"), ("k1e300", s300, "fail"),
            ("k1e-300", stiny, "fail"), ("b1e300", bias300, "fail"), ("singular-mis", sing, "fail"),
            ("singular-mis2", sing2, "fail"), ("mis-nan", misnan, "fail"), ("k2-huge", k2, "fail"),
            ("k2-neg-huge", k2neg, "fail"), ("sd-neg", sdneg, "fail"), ("sd-nan", sdnan, "fail"),
            ("not-run", notrun, "fail"), ("failed", failed, "fail"), ("version2", v2, "fail"), ("no-gyro", nogyro, "any"),
            ("flipped", flip, "any"), ("ctrl-method", ctrl, "any"), ("ctrl-label", label, "any"), ("bad-cov", cov, "fail"),
            ("int-overflow", ints, "fail"), ("lat-1000", site, "fail"), ("gravity-neg", grav, "fail"),
            ("string-number", strnum, "fail"), ("short-array", arr2, "fail")]
    for name, f, expect in muts:
        e_apply = "fail" if name not in ("flipped", "ctrl-method", "ctrl-label") else "any"
        cs.append(Case("apply-cal-" + name, "3-params", ["apply", "-c", "{d}/x.json", "{d}/s/imu.csv", "-q", "--out", "{d}/o.csv"],
                       e_apply, cal_mut(f), ["o.csv"]))
        cs.append(Case("compare-cal-" + name, "3-params", ["compare", "{d}/r.json", "{d}/x.json", "-q", "--json", "{d}/o.json"],
                       expect if name != "no-gyro" else "any", cal_mut(f), ["o.json"]))
        cs.append(Case("report-cal-" + name, "3-params", ["report", "{d}/x.json", "-q", "--out", "{d}/o.html"],
                       expect if name not in ("no-gyro", "flipped") else "any", cal_mut(f), ["o.html"]))
        cs.append(Case("accelcal-" + name, "3-params", ["calibrate", "{d}/s", "--method", "tilt-aided", "--accel-calibration",
                                                        "{d}/x.json", "-q", "--out", "{d}/o.json"],
                       expect if name not in ("no-gyro", "ctrl-method", "ctrl-label") else "any", cal_mut(f), ["o.json"]))

    def imu_mut(f):
        def setup(d):
            j = jload(d, "s/truth.json")
            f(j)
            jwrite(d, "x.json", j)
        return setup

    def i0(j): j["gyro"]["scale_factor"][0] = 0
    def i300(j): j["accel"]["scale_factor"][0] = 1e300
    def ib300(j): j["gyro"]["bias"][0] = 1e300
    def inoise(j): j["gyro"]["white_noise_density"][0] = -1
    def ibi(j): j["accel"]["bias_instability"][0] = -1
    def iq(j): j["accel"]["quantization_counts"][0] = -3
    def imis(j): j["gyro"]["misalignment"] = [[-1, 0, 0], [0, -1, 0], [0, 0, -1]]
    def ik2(j): j["accel"]["second_order"] = [1, 1, 1]
    def ig(j): j["gyro"]["g_sensitivity"] = [[1e300, 0, 0], [0, 0, 0], [0, 0, 0]]
    def inone(j): del j["gyro"]; del j["accel"]
    def itype(j): j["gyro"]["scale_factor"] = "big"
    def iflip(j): j["gyro"]["scale_factor"] = [-x for x in j["gyro"]["scale_factor"]]
    def ibig_noise(j): j["gyro"]["white_noise_density"] = [1e300, 1e300, 1e300]
    def isb(j): j["gyro"]["session_bias"] = [1, 2]
    imuts = [("k0", i0, "fail"), ("k1e300", i300, "fail"), ("b1e300", ib300, "fail"), ("noise-neg", inoise, "fail"),
             ("bi-neg", ibi, "fail"), ("quant-neg", iq, "fail"), ("singular-mis", imis, "fail"), ("k2-huge", ik2, "fail"),
             ("gsens-1e300", ig, "fail"), ("no-triads", inone, "fail"), ("wrong-type", itype, "fail"),
             ("noise-1e300", ibig_noise, "fail"), ("session-bias-short", isb, "fail")]
    for name, f, expect in imuts:
        cs.append(Case("simimu-" + name, "3-params", ["simulate", "--imu", "{d}/x.json", "--dwell", "5", "--rate", "20",
                                                      "-q", "--out", "{d}/n"], expect, imu_mut(f), ["n/imu.csv"]))
        cs.append(Case("prior-" + name, "3-params", ["calibrate", "{d}/s", "--method", "norm-lm", "--prior", "{d}/x.json",
                                                     "-q", "--out", "{d}/o.json"], expect, imu_mut(f), ["o.json"]))
        cs.append(Case("truth-" + name, "3-params", ["compare", "{d}/r.json", "--truth", "{d}/x.json", "-q", "--json",
                                                     "{d}/o.json"], expect if name != "session-bias-short" else "fail",
                       imu_mut(f), ["o.json"]))
    cs.append(Case("truth-flipped-sign", "9-physics", ["compare", "{d}/r.json", "--truth", "{d}/x.json", "-q", "--json", "{d}/o.json"],
                   "fail", imu_mut(iflip), ["o.json"]))

    def proc(steps):
        return lambda d: jwrite(d, "p.json", {"name": "p", "steps": steps})
    S = lambda l, **k: dict({"static": l}, **k)
    procs = [
        ("empty", []), ("dur-1e300", [S("ENU", duration_s=1e300)] + [S(x) for x in ["NED", "UNW", "DNE", "NUE", "EDN"]]),
        ("dur-neg", [S("ENU", duration_s=-1)]), ("dur-string", [S("ENU", duration_s="5")]),
        ("letters-bad", [S("XYZ")]), ("letters-ctrl", [S("EN\x1bU")]),
        ("quat-zero", [{"static": {"quaternion": [0, 0, 0, 0]}}]), ("quat-nan", [{"static": {"quaternion": ["a", 0, 0, 0]}}]),
        ("rotate-rate-tiny", [S("ENU"), {"rotate": {"start": "ENU", "axis": "U", "rate_deg_s": 1e-300, "turns": 1}}]),
        ("rotate-turns-1e9", [S("ENU"), {"rotate": {"start": "ENU", "axis": "U", "rate_deg_s": 10, "turns": 1e9}}]),
        ("rotate-rate-1e300", [S("ENU"), {"rotate": {"start": "ENU", "axis": "U", "rate_deg_s": 1e300, "turns": 1}}]),
        ("rotate-axis-nan", [S("ENU"), {"rotate": {"start": "ENU", "axis": [0, 0, "x"], "rate_deg_s": 10, "turns": 1}}]),
        ("rotate-axis-short", [S("ENU"), {"rotate": {"start": "ENU", "axis": [0, 1], "rate_deg_s": 10, "turns": 1}}]),
        ("turn-first", [{"turn": {"axis": "x", "angle_deg": 90, "duration_s": 5}}]),
        ("turn-1e300", [S("ENU"), {"turn": {"axis": "x", "angle_deg": 1e300, "duration_s": 5}}]),
        ("turn-dur-1e300", [S("ENU"), {"turn": {"axis": "x", "angle_deg": 90, "duration_s": 1e300}}]),
        ("many-steps", [S("ENU", duration_s=1e-3)] * 200000),
        ("not-object", "steps"), ("steps-not-list", None),
    ]
    for name, steps in procs:
        if steps is None:
            setup = lambda d: jwrite(d, "p.json", {"name": "p", "steps": {"a": 1}})
        elif steps == "steps":
            setup = lambda d: jwrite(d, "p.json", [1, 2])
        else:
            setup = proc(steps)
        cs.append(Case("proc-" + name, "3-params", ["simulate", "--procedure", "{d}/p.json", "--dwell", "5", "--rate", "20",
                                                    "-q", "--out", "{d}/n"], "fail", setup, ["n/imu.csv", "n/session.json"]))
    # Class 4: sessions against their recording.
    def ses_mut(f, target="u.json"):
        def setup(d):
            j = jload(d, "u.json" if target == "u.json" else "s/session.json")
            f(j)
            jwrite(d, target, j)
        return setup

    def dup(j): j["positions"].append(dict(j["positions"][0]))
    def overlap(j): j["positions"][1]["start_s"] = j["positions"][0]["end_s"] - 2
    def past_end(j): j["positions"][-1]["end_s"] += 100
    def beyond(j): j["positions"][-1]["start_s"] += 1000; j["positions"][-1]["end_s"] += 1000
    def before(j): j["positions"][0]["start_s"] = -50
    def slew(j): j["positions"][0]["end_s"] = j["positions"][1]["end_s"]; del j["positions"][1]
    def slew2(j): j["positions"][2]["start_s"] -= 3
    def short(j): j["positions"][0]["end_s"] = j["positions"][0]["start_s"] + 0.5
    def samples_big(j): j["positions"][0] = {"label": "a", "start_sample": 0, "end_sample": 10**19}
    def samples_float(j): j["positions"][0] = {"label": "a", "start_sample": 0.5, "end_sample": 10}
    def samples_neg(j): j["positions"][0] = {"label": "a", "start_sample": -1, "end_sample": 10}
    def version(j): j["version"] = 7
    def fmt_(j): j["format"] = "something"
    def rate(j): j["sample_rate_hz"] = 1000
    def rate0(j): j["sample_rate_hz"] = 0
    def rec_other(j): j["recording"] = "other.csv"
    def rec_self(j): j["recording"] = "session.json"
    def rec_dir(j): j["recording"] = "."
    def rec_abs(j): j["recording"] = "/etc/passwd"
    def rec_three(j): j["recording"] = ["a", "b", "c"]
    def units(j): j["units"] = {"time": "fortnight"}
    def units_gyro_accel(j): j["units"] = {"gyro": "m/s^2"}
    def lbl(j): j["positions"][0]["label"] = "\x1b[31mred\x07"
    def lbl_long(j): j["positions"][0]["label"] = "L" * 1_000_000
    def nopos(j): j["positions"] = []
    def site_bad(j): j["site"] = {"latitude_deg": 95, "height_m": 0}
    def site_g(j): j["site"]["gravity_mps2"] = 1e300
    def er(j): j["site"]["earth_rate_radps"] = -1
    def er0(j): j["site"]["earth_rate_radps"] = 0
    def nominal0(j): j["nominal"]["accel"]["scale_factor"][0] = 0
    def nominal300(j): j["nominal"]["accel"]["bias"][0] = 1e300
    def pos_many(j): j["positions"] = [dict(j["positions"][0], label="p%d" % i) for i in range(20000)]
    def inverted(j): j["positions"][0]["start_s"], j["positions"][0]["end_s"] = j["positions"][0]["end_s"], j["positions"][0]["start_s"]
    def nan_window(j): j["positions"][0]["start_s"] = "nan"
    def huge_window(j): j["positions"][0]["end_s"] = 1e308
    smuts = [("duplicate", dup), ("overlap", overlap), ("past-end", past_end), ("beyond", beyond), ("before-start", before),
             ("covers-slew", slew), ("into-slew", slew2), ("short", short), ("samples-1e19", samples_big),
             ("samples-float", samples_float), ("samples-neg", samples_neg), ("version-7", version), ("format", fmt_),
             ("rate-mismatch", rate), ("rate-0", rate0), ("units-bad", units), ("units-swapped", units_gyro_accel),
             ("label-ctrl", lbl), ("label-1MB", lbl_long), ("no-positions", nopos), ("site-lat-95", site_bad),
             ("site-g-1e300", site_g), ("earth-rate-neg", er), ("earth-rate-0", er0), ("nominal-k0", nominal0),
             ("nominal-b1e300", nominal300), ("20000-positions", pos_many), ("inverted", inverted), ("nan-window", nan_window),
             ("huge-window", huge_window)]
    for name, f in smuts:
        cs.append(Case("session-" + name, "4-session", ["calibrate", "{d}/s/imu.csv", "--session", "{d}/u.json", "--method",
                                                        "norm-lm", "-q", "--out", "{d}/o.json"], "fail", ses_mut(f), ["o.json"]))
        cs.append(Case("sesdir-" + name, "4-session", ["calibrate", "{d}/s", "--method", "norm-lm", "-q", "--out", "{d}/o.json"],
                       "fail", ses_mut(f, "s/session.json"), ["o.json"]))
    def rec_missing(j): j["recording"] = "gone.csv"
    for name, f in [("rec-other", rec_other), ("rec-self", rec_self), ("rec-dir", rec_dir), ("rec-abs", rec_abs),
                    ("rec-three", rec_three), ("rec-missing", rec_missing)]:
        cs.append(Case("sesdir-" + name, "4-session", ["calibrate", "{d}/s", "--method", "norm-lm", "-q", "--out", "{d}/o.json"],
                       "fail", ses_mut(f, "s/session.json"), ["o.json"]))
        cs.append(Case("session-" + name, "4-session", ["calibrate", "{d}/s/imu.csv", "--session", "{d}/u.json", "--method",
                                                        "norm-lm", "-q", "--out", "{d}/o.json"], "fail", ses_mut(f), ["o.json"]))
    cs.append(Case("session-trim-large", "8-message", ["calibrate", "{d}/s", "--method", "norm-lm", "--trim", "2.5", "-q", "--out",
                                                       "{d}/o.json"], "fail", None, ["o.json"],
                   check=lambda d, rc, o, e: "advice blames a short recording for a large --trim" if b"shorter than" in e else None))
    cs.append(Case("rate-session-dup", "4-session", ["calibrate", "{d}/rt", "--method", "rate", "-q", "--out", "{d}/o.json"], "fail",
                   lambda d: (lambda j: (j["rotations"].append(dict(j["rotations"][0])), jwrite(d, "rt/session.json", j)))(jload(d, "rt/session.json")),
                   ["o.json"]))
    # Class 5: outputs.
    out_cases = [
        ("calibrate-out-is-session", ["calibrate", "{d}/s", "--method", "norm-lm", "--force", "-q", "--out", "{d}/s/session.json"]),
        ("calibrate-out-is-imu", ["calibrate", "{d}/s", "--method", "norm-lm", "--force", "-q", "--out", "{d}/s/imu.csv"]),
        ("calibrate-out-is-prior", ["calibrate", "{d}/s", "--method", "norm-lm", "--prior", "{d}/prior.json", "--force", "-q",
                                    "--out", "{d}/prior.json"]),
        ("calibrate-out-is-recording", ["calibrate", "{d}/s/imu.csv", "--session", "{d}/u.json", "--method", "norm-lm", "--force",
                                        "-q", "--out", "{d}/u.json"]),
        ("calibrate-failure-is-out", ["calibrate", "{d}/s", "--method", "norm-lm", "-q", "--out", "{d}/o.json",
                                      "--report-failure", "{d}/o.json"]),
        ("calibrate-failure-is-session", ["calibrate", "{d}/s", "--method", "rate", "--force", "-q", "--out", "{d}/o.json",
                                          "--report-failure", "{d}/s/session.json"]),
        ("apply-out-is-in", ["apply", "-c", "{d}/r.json", "{d}/si.csv", "--force", "-q", "--out", "{d}/si.csv"]),
        ("apply-out-is-cal", ["apply", "-c", "{d}/r.json", "{d}/s/imu.csv", "--force", "-q", "--out", "{d}/r.json"]),
        ("apply-out-hardlink", ["apply", "-c", "{d}/r.json", "{d}/s/imu.csv", "--force", "-q", "--out", "{d}/hl.csv"]),
        ("apply-out-symlink", ["apply", "-c", "{d}/r.json", "{d}/s/imu.csv", "--force", "-q", "--out", "{d}/sl.csv"]),
        ("apply-out-dotdot", ["apply", "-c", "{d}/r.json", "{d}/s/imu.csv", "--force", "-q", "--out", "{d}/s/../s/imu.csv"]),
        ("allan-out-is-in", ["allan", "{d}/si.csv", "--force", "--quiet", "--out", "{d}/si.csv"]),
        ("allan-kalibr-is-out", ["allan", "{d}/si.csv", "--quiet", "--out", "{d}/o.json", "--kalibr", "{d}/o.json"]),
        ("allan-kalibr-is-in", ["allan", "{d}/si.csv", "--force", "--quiet", "--out", "{d}/o.json", "--kalibr", "{d}/si.csv"]),
        ("detect-out-is-in", ["detect", "{d}/hs/imu.csv", "--force", "-q", "--out", "{d}/hs/imu.csv"]),
        ("detect-session-is-out", ["detect", "{d}/hs/imu.csv", "-q", "--out", "{d}/o.json", "--write-session", "{d}/o.json"]),
        ("detect-session-is-prior", ["detect", "{d}/hs/imu.csv", "--prior", "{d}/prior.json", "--force", "-q",
                                     "--write-session", "{d}/prior.json"]),
        ("report-out-is-result", ["report", "{d}/r.json", "--force", "-q", "--out", "{d}/r.json"]),
        ("report-out-is-allan", ["report", "{d}/r.json", "--allan", "{d}/a.json", "--force", "-q", "--out", "{d}/a.json"]),
        ("report-out-is-session-imu", ["report", "{d}/r.json", "--session", "{d}/s", "--force", "-q", "--out", "{d}/s/imu.csv"]),
        ("compare-json-is-result", ["compare", "{d}/r.json", "--force", "-q", "--json", "{d}/r.json"]),
        ("compare-json-is-csv", ["compare", "{d}/r.json", "-q", "--json", "{d}/o.json", "--csv", "{d}/o.json"]),
        ("compare-csv-is-truth", ["compare", "{d}/r.json", "--truth", "{d}/s/truth.json", "--force", "-q", "--csv", "{d}/s/truth.json"]),
        ("simulate-out-holds-imu", ["simulate", "--imu", "{d}/s/truth.json", "--dwell", "5", "--rate", "20", "--force", "-q",
                                    "--out", "{d}/s"]),
        ("simulate-out-holds-proc", ["simulate", "--procedure", "{d}/s/session.json", "--dwell", "5", "--rate", "20", "--force",
                                     "-q", "--out", "{d}/s"]),
        ("demo-without-force", ["demo", "--out", "{d}/dm"]),
        ("dangling-out", ["allan", "{d}/si.csv", "--quiet", "--out", "{d}/dang.json"]),
        ("dangling-out-apply", ["apply", "-c", "{d}/r.json", "{d}/s/imu.csv", "-q", "--out", "{d}/dang.json"]),
        ("dangling-simulate", ["simulate", "--dwell", "5", "--rate", "20", "-q", "--out", "{d}/dangdir"]),
        ("existing-simulate-partial", ["simulate", "--dwell", "5", "--rate", "20", "-q", "--out", "{d}/part"]),
    ]

    def out_setup(d):
        os.link(os.path.join(d, "s/imu.csv"), os.path.join(d, "hl.csv"))
        os.symlink("s/imu.csv", os.path.join(d, "sl.csv"))
        os.symlink("nowhere.json", os.path.join(d, "dang.json"))
        os.makedirs(os.path.join(d, "dangdir"))
        os.symlink("../nowhere.csv", os.path.join(d, "dangdir", "imu.csv"))
        os.makedirs(os.path.join(d, "dm"))
        write(d, "dm/report.html", "keep me\n")
        os.makedirs(os.path.join(d, "part"))
        write(d, "part/truth.json", "keep me\n")

    for name, args in out_cases:
        cs.append(Case("out-" + name, "5-outputs", args, "fail", out_setup, ["o.json"],
                       keep=["s/session.json", "s/imu.csv", "s/truth.json", "prior.json", "u.json", "si.csv", "r.json", "a.json",
                             "hs/imu.csv", "dm/report.html", "part/truth.json"]))
    # Class 7: options that do nothing, column maps.
    noeffect = [
        ("latitude-on-sited-session", ["calibrate", "{d}/s", "--method", "norm-lm", "--latitude", "10", "-q", "--out", "{d}/o.json"]),
        ("height-on-sited-session", ["calibrate", "{d}/s", "--method", "norm-lm", "--latitude", "43.88", "--height", "5000", "-q", "--out", "{d}/o.json"]),
        ("time-unit-on-session", ["calibrate", "{d}/s", "--method", "norm-lm", "--time-unit", "ms", "-q", "--out", "{d}/o.json"]),
        ("gyro-unit-on-session", ["calibrate", "{d}/s", "--method", "norm-lm", "--gyro-unit", "deg/s", "-q", "--out", "{d}/o.json"]),
        ("rate-on-session", ["calibrate", "{d}/s", "--method", "norm-lm", "--rate", "100", "-q", "--out", "{d}/o.json"]),
        ("accelcal-norm-lm", ["calibrate", "{d}/s", "--method", "norm-lm", "--accel-calibration", "{d}/r.json", "-q", "--out", "{d}/o.json"]),
        ("detector-on-session", ["calibrate", "{d}/s", "--method", "norm-lm", "--window", "51", "-q", "--out", "{d}/o.json"]),
        ("min-intervals-on-session", ["calibrate", "{d}/s", "--method", "norm-lm", "--min-intervals", "20", "-q", "--out", "{d}/o.json"]),
        ("gyro-bias-without-ri", ["calibrate", "{d}/s", "--method", "norm-lm", "--gyro-bias", "fit", "-q", "--out", "{d}/o.json"]),
        ("trim-without-session", ["calibrate", "{d}/hs/imu.csv", "--method", "norm-lm", "--gravity", "9.8", "--trim", "5", "-q", "--out", "{d}/o.json"]),
        ("max-iter-known-attitude", ["calibrate", "{d}/s", "--method", "known-attitude", "--max-iterations", "5", "-q", "--out", "{d}/o.json"]),
        ("gravity-gyro-only", ["calibrate", "{d}/s", "--method", "norm-lm", "--sensor", "gyro", "--gravity", "9.7", "-q", "--out", "{d}/o.json"]),
        ("turns-not-rate", ["simulate", "--procedure", "best6", "--turns", "3", "--dwell", "5", "--rate", "20", "-q", "--out", "{d}/n"]),
        ("turn-rate-not-rate", ["simulate", "--procedure", "best6", "--turn-rate-deg-s", "3", "--dwell", "5", "--rate", "20", "-q", "--out", "{d}/n"]),
        ("jitter-with-resample", ["allan", "{d}/si.csv", "--resample", "--jitter-tolerance", "0.5", "--quiet", "--out", "{d}/o.json"]),
        ("detect-prior-without-session", ["detect", "{d}/hs/imu.csv", "--prior", "{d}/prior.json", "-q", "--out", "{d}/o.json"]),
        ("report-max-points-no-session", ["report", "{d}/r.json", "--max-points", "100", "-q", "--out", "{d}/o.html"]),
        ("report-reader-no-session", ["report", "{d}/r.json", "--delimiter", "tab", "-q", "--out", "{d}/o.html"]),
        ("compare-repeat-one-result", ["compare", "{d}/r.json", "--gyro-bias-repeatability-degph", "0.1", "-q"]),
        ("labels-count", ["compare", "{d}/r.json", "--label", "a", "--label", "b", "-q"]),
        ("columns-twice", ["allan", "{d}/si.csv", "--columns", "gx=2,gx=3", "--quiet", "--out", "{d}/o.json"]),
        ("columns-same-col", ["allan", "{d}/si.csv", "--columns", "gx=2,gy=2", "--quiet", "--out", "{d}/o.json"]),
        ("columns-imu-tk", ["allan", "{d}/si.csv", "{d}/si.csv", "--columns", "gx=2", "--quiet", "--out", "{d}/o.json"]),
        ("columns-on-session", ["calibrate", "{d}/s", "--method", "norm-lm", "--columns", "gx=gy,gy=gx", "-q", "--out", "{d}/o.json"]),
        ("delimiter-wrong", ["allan", "{d}/si.csv", "--delimiter", "tab", "--quiet", "--out", "{d}/o.json"]),
        ("header-no", ["allan", "{d}/si.csv", "--header", "no", "--quiet", "--out", "{d}/o.json"]),
        ("channels-dup", ["allan", "{d}/si.csv", "--channels", "gx,gx", "--quiet", "--out", "{d}/o.json"]),
        ("kalibr-counts", ["allan", "{d}/s/imu.csv", "--gyro-unit", "counts", "--accel-unit", "counts", "--kalibr", "{d}/k.yaml", "--quiet", "--out", "{d}/o.json"]),
        ("skip-bad-lines-clean", ["apply", "-c", "{d}/r.json", "{d}/s/imu.csv", "--comment", "", "-q", "--out", "{d}/o.csv"]),
        # Round 2 (issue 18, class 7): more flags against inputs and methods they do not apply to.
        ("turn-heading-sd-no-procedure", ["calibrate", "{d}/hs/imu.csv", "--method", "norm-lm", "--gravity", "9.8",
                                          "--turn-heading-sd", "0.5", "-q", "--out", "{d}/o.json"]),
        ("edge-trim-on-session", ["calibrate", "{d}/s", "--method", "norm-lm", "--edge-trim", "1", "-q", "--out", "{d}/o.json"]),
        ("max-iter-rate", ["calibrate", "{d}/rt", "--method", "rate", "--max-iterations", "5", "-q", "--out", "{d}/o.json"]),
        ("gravity-rate", ["calibrate", "{d}/rt", "--method", "rate", "--gravity", "9.8", "-q", "--out", "{d}/o.json"]),
        ("accelcal-known-attitude", ["calibrate", "{d}/s", "--method", "known-attitude", "--accel-calibration", "{d}/r.json",
                                     "-q", "--out", "{d}/o.json"]),
        ("accel-unit-on-session", ["calibrate", "{d}/s", "--method", "norm-lm", "--accel-unit", "g", "-q", "--out", "{d}/o.json"]),
        ("latitude-on-session-file", ["calibrate", "{d}/s/imu.csv", "--session", "{d}/u.json", "--method", "norm-lm",
                                      "--latitude", "10", "-q", "--out", "{d}/o.json"]),
        ("compare-accel-repeat-one", ["compare", "{d}/r.json", "--accel-bias-repeatability-ug", "5", "-q"]),
        ("report-rate-no-session", ["report", "{d}/r.json", "--rate", "100", "-q", "--out", "{d}/o.html"]),
    ]
    for name, args in noeffect:
        cs.append(Case("opt-" + name, "7-options", args, "fail", None, ["o.json", "o.csv", "o.html", "n/imu.csv"]))
    # Class 8: integer and number options.
    ints = [
        ("min-intervals-neg", ["calibrate", "{d}/hs/imu.csv", "--method", "norm-lm", "--gravity", "9.8", "--min-intervals", "-1", "-q", "--out", "{d}/o.json"]),
        ("window-neg", ["detect", "{d}/hs/imu.csv", "--window", "-101", "-q", "--out", "{d}/o.json"]),
        ("window-huge", ["detect", "{d}/hs/imu.csv", "--window", "99999999999", "-q", "--out", "{d}/o.json"]),
        ("window-1e9", ["detect", "{d}/hs/imu.csv", "--window", "1000000001", "-q", "--out", "{d}/o.json"]),
        ("min-intervals-huge", ["detect", "{d}/hs/imu.csv", "--min-intervals", "18446744073709551615", "-q", "--out", "{d}/o.json"]),
        ("init-huge", ["detect", "{d}/hs/imu.csv", "--init", "1e300", "-q", "--out", "{d}/o.json"]),
        ("init-nan", ["detect", "{d}/hs/imu.csv", "--init", "nan", "-q", "--out", "{d}/o.json"]),
        ("min-duration-inf", ["detect", "{d}/hs/imu.csv", "--min-duration", "inf", "-q", "--out", "{d}/o.json"]),
        ("edge-trim-nan", ["detect", "{d}/hs/imu.csv", "--edge-trim", "nan", "-q", "--out", "{d}/o.json"]),
        ("multipliers-empty", ["detect", "{d}/hs/imu.csv", "--multipliers", ",", "-q", "--out", "{d}/o.json"]),
        ("multipliers-1e308", ["detect", "{d}/hs/imu.csv", "--multipliers", "1e308", "-q", "--out", "{d}/o.json"]),
        ("max-iter-neg", ["calibrate", "{d}/s", "--method", "norm-lm", "--max-iterations", "-1", "-q", "--out", "{d}/o.json"]),
        ("max-iter-huge", ["calibrate", "{d}/s", "--method", "norm-lm", "--max-iterations", "4294967297", "-q", "--out", "{d}/o.json"]),
        ("max-iter-2e9", ["calibrate", "{d}/s", "--method", "norm-lm", "--max-iterations", "2000000000", "-q", "--out", "{d}/o.json"]),
        ("trim-nan", ["calibrate", "{d}/s", "--method", "norm-lm", "--trim", "nan", "-q", "--out", "{d}/o.json"]),
        ("trim-1e300", ["calibrate", "{d}/s", "--method", "norm-lm", "--trim", "1e300", "-q", "--out", "{d}/o.json"]),
        ("gravity-nan", ["calibrate", "{d}/hs/imu.csv", "--method", "norm-lm", "--gravity", "nan", "-q", "--out", "{d}/o.json"]),
        ("threads-neg", ["allan", "{d}/si.csv", "--threads", "-3", "--quiet", "--out", "{d}/o.json"]),
        ("threads-huge", ["allan", "{d}/si.csv", "--threads", "100000", "--quiet", "--out", "{d}/o.json"]),
        ("taus-zero", ["allan", "{d}/si.csv", "--taus", "0-per-decade", "--quiet", "--out", "{d}/o.json"]),
        ("taus-neg", ["allan", "{d}/si.csv", "--taus", "-5-per-decade", "--quiet", "--out", "{d}/o.json"]),
        ("taus-huge", ["allan", "{d}/si.csv", "--taus", "100000000-per-decade", "--quiet", "--out", "{d}/o.json"]),
        ("taus-junk", ["allan", "{d}/si.csv", "--taus", "\x1b[31m", "--quiet", "--out", "{d}/o.json"]),
        ("jitter-nan", ["allan", "{d}/si.csv", "--jitter-tolerance", "nan", "--quiet", "--out", "{d}/o.json"]),
        ("rate-neg", ["allan", "{d}/si.csv", "--rate", "-1", "--quiet", "--out", "{d}/o.json"]),
        ("scale-nan", ["allan", "{d}/si.csv", "--gyro-scale", "nan", "--quiet", "--out", "{d}/o.json"]),
        ("scale-1e308", ["apply", "-c", "{d}/r.json", "{d}/s/imu.csv", "--gyro-scale", "1e308", "-q", "--out", "{d}/o.csv"]),
        ("max-points-neg", ["report", "{d}/r.json", "--session", "{d}/s", "--max-points", "-1", "-q", "--out", "{d}/o.html"]),
        ("max-points-0", ["report", "{d}/r.json", "--session", "{d}/s", "--max-points", "0", "-q", "--out", "{d}/o.html"]),
        ("repeat-nan", ["compare", "{d}/r.json", "--gyro-bias-repeatability-degph", "nan", "-q"]),
        ("repeat-inf", ["compare", "{d}/r.json", "{d}/r.json", "--accel-bias-repeatability-ug", "inf", "-q"]),
        ("seed-neg-demo", ["demo", "--seed", "-1", "--out", "{d}/dm"]),
        ("unit-junk", ["allan", "{d}/si.csv", "--gyro-unit", "parsecs\x07", "--quiet", "--out", "{d}/o.json"]),
        ("method-ctrl", ["calibrate", "{d}/s", "--method", "\x1b]0;x\x07", "-q", "--out", "{d}/o.json"]),
        ("columns-ctrl", ["allan", "{d}/si.csv", "--columns", "gx=\x1b[2J", "--quiet", "--out", "{d}/o.json"]),
        ("sensor-junk", ["calibrate", "{d}/s", "--method", "norm-lm", "--sensor", "x" * 100000, "-q", "--out", "{d}/o.json"]),
    ]
    for name, args in ints:
        cs.append(Case("num-" + name, "8-message", args, "fail", None, ["o.json", "o.csv", "o.html"]))
    # Class 9: physics.
    cs.append(Case("allan-counts", "9-physics", ["allan", "{d}/s/imu.csv", "--quiet", "--out", "{d}/o.json"], "fail", None, ["o.json"]))
    cs.append(Case("allan-counts-hs", "9-physics", ["allan", "{d}/hs/imu.csv", "--quiet", "--out", "{d}/o.json"], "fail", None, ["o.json"]))
    cs.append(Case("allan-counts-kalibr", "9-physics", ["allan", "{d}/s/imu.csv", "--quiet", "--out", "{d}/o.json", "--kalibr", "{d}/k.yaml"],
                   "fail", None, ["o.json"]))
    cs.append(Case("compare-flipped", "9-physics", ["compare", "{d}/r.json", "{d}/x.json", "-q", "--json", "{d}/o.json"], "fail",
                   cal_mut(flip), ["o.json"]))
    cs.append(Case("apply-counts-as-si", "9-physics", ["apply", "-c", "{d}/r.json", "{d}/si.csv", "-q", "--out", "{d}/o.csv"], "any",
                   None, ["o.csv"]))
    cs.append(Case("ok-calibrate", "0-ok", ["calibrate", "{d}/s", "--method", "norm-lm", "-q", "--out", "{d}/o.json"], "ok", None, ["o.json"]))
    cs.append(Case("ok-allan", "0-ok", ["allan", "{d}/si.csv", "--quiet", "--out", "{d}/o.json"], "ok", None, ["o.json"]))
    cs.append(Case("ok-apply", "0-ok", ["apply", "-c", "{d}/r.json", "{d}/s/imu.csv", "-q", "--out", "{d}/o.csv"], "ok", None, ["o.csv"]))
    cs.append(Case("ok-detect", "0-ok", ["detect", "{d}/hs/imu.csv", "-q", "--out", "{d}/o.json"], "ok", None, ["o.json"]))
    cs.append(Case("ok-report", "0-ok", ["report", "{d}/r.json", "--session", "{d}/s", "-q", "--out", "{d}/o.html"], "ok", None, ["o.html"]))
    cs.append(Case("ok-compare", "0-ok", ["compare", "{d}/r.json", "--truth", "{d}/s/truth.json", "-q", "--json", "{d}/o.json"], "ok", None, ["o.json"]))
    # Round 2: the refusals of options that do nothing must not refuse options that do something.
    cs.append(Case("ok-gravity-on-session", "0-ok", ["calibrate", "{d}/s", "--method", "norm-lm", "--gravity", "9.8045", "-q",
                                                     "--out", "{d}/o.json"], "ok", None, ["o.json"]))
    cs.append(Case("ok-tilt-accelcal", "0-ok", ["calibrate", "{d}/s", "--method", "tilt-aided", "--accel-calibration", "{d}/r.json",
                                                "-q", "--out", "{d}/o.json"], "ok", None, ["o.json"]))
    cs.append(Case("ok-session-file-units", "0-ok", ["calibrate", "{d}/s/imu.csv", "--session", "{d}/u.json", "--gyro-unit",
                                                     "counts", "--method", "norm-lm", "-q", "--out", "{d}/o.json"], "ok", None,
                   ["o.json"]))
    cs.append(Case("ok-report-session", "0-ok", ["report", "{d}/r.json", "--session", "{d}/s", "--max-points", "100", "-q",
                                                 "--out", "{d}/o.html"], "ok", None, ["o.html"]))
    cs.append(Case("ok-session", "0-ok", ["calibrate", "{d}/s/imu.csv", "--session", "{d}/u.json", "--method", "norm-lm", "-q", "--out", "{d}/o.json"], "ok", None, ["o.json"]))
    return cs


def main():
    global ARGS
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cli", default="build/strapcal")
    ap.add_argument("--timeout", type=float, default=20)
    ap.add_argument("--only", default="")
    ap.add_argument("-v", "--verbose", action="store_true")
    ARGS = ap.parse_args()
    ARGS.cli = os.path.abspath(ARGS.cli)
    scratch = tempfile.mkdtemp(prefix="strapcal-adversary-")
    os.chmod(scratch, 0o755)
    base = os.path.join(scratch, "base")
    build_base(ARGS.cli, base)
    all_cases = [c for c in cases(base) if ARGS.only in c.name]
    t0 = time.time()
    for c in all_cases:
        run(c, base, scratch)
    shutil.rmtree(scratch, ignore_errors=True)
    kinds = ["internal", "hang", "silent", "destroyed", "leftover", "message", "refused"]
    print("strapcal adversary: %d runs in %.0f s (%s)" % (RUNS, time.time() - t0, ARGS.cli))
    klasses = sorted({c.klass for c in all_cases})
    print("%-11s" % "class" + "".join("%10s" % k for k in kinds))
    for k in klasses:
        print("%-11s" % k + "".join("%10d" % COUNTS.get((k, x), 0) for x in kinds))
    print("%-11s" % "total" + "".join("%10d" % COUNTS.get(x, 0) for x in kinds))


if __name__ == "__main__":
    main()
