#!/usr/bin/env python3
"""Units per second of a production batch of simulated best6 paper-fog units (300 s dwells at
200 Hz: 0.37 M samples a unit): `strapcal batch --jobs J` and python/examples/dask_batch.py with W
workers on a LocalCluster, for 1, 2, ... up to --max-cores; and Monte Carlo trials per second (a
trial: simulate + calibrate in memory, no files) through strapcal.calibrate_many, with a plain
Python loop of simulate() + calibrate() as the baseline of the same run.

    PYTHONPATH=build/python /usr/bin/python3 bench/batch_bench.py --build build --units 1000

The machine may be shared: the load average is printed before and after, and the CPU time
(user + system) per unit, which load changes less than the wall time.
"""
import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time


def load():
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


def child_cpu():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def manifest(n, dwell, first_seed=1):
    return {"format": "strapcal-batch", "version": 1,
            "defaults": {"simulate": {"procedure": "best6", "imu": "paper-fog", "dwell_s": dwell}},
            "simulate_units": {"count": n, "first_seed": first_seed}}


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--build", default="build")
    p.add_argument("--units", type=int, default=1000)
    p.add_argument("--mc-trials", type=int, default=0, help="Monte Carlo trials (default: --units)")
    p.add_argument("--dwell", type=float, default=300)
    p.add_argument("--max-cores", type=int, default=os.cpu_count())
    p.add_argument("--skip-dask", action="store_true")
    p.add_argument("--only-mc", action="store_true", help="only the Monte Carlo trials/s")
    a = p.parse_args()
    cli = os.path.join(a.build, "strapcal")
    example = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "python", "examples", "dask_batch.py")
    cores = list(range(1, a.max_cores + 1))
    tmp = tempfile.mkdtemp(prefix="strapcal_batch_bench_")
    print(f"load average {load()}, {os.cpu_count()} cores; {a.units} simulated best6 paper-fog units, "
          f"dwell {a.dwell:g} s")
    try:
        mpath = os.path.join(tmp, "manifest.json")
        with open(mpath, "w") as f:
            json.dump(manifest(a.units, a.dwell), f)
        base = None
        for j in ([] if a.only_mc else cores):
            out = os.path.join(tmp, f"batch{j}")
            c0, t0 = child_cpu(), time.perf_counter()
            r = subprocess.run([cli, "batch", mpath, "--out", out, "--jobs", str(j), "--quiet"],
                               capture_output=True, text=True)
            wall, cpu = time.perf_counter() - t0, child_cpu() - c0
            assert r.returncode == 0, r.stdout + r.stderr
            s = json.load(open(os.path.join(out, "summary.json")))
            assert s["passed"] == a.units
            base = base or wall
            print(f"strapcal batch --jobs {j}: {a.units / wall:7.2f} units/s  (wall {wall:6.1f} s, "
                  f"speed-up {base / wall:4.2f}, CPU {cpu / a.units * 1e3:5.1f} ms/unit)")
        if not a.skip_dask and not a.only_mc:
            for w in cores:
                out = os.path.join(tmp, f"dask{w}")
                t0 = time.perf_counter()
                r = subprocess.run([sys.executable, example, "--units", str(a.units), "--workers", str(w),
                                    "--dwell", str(a.dwell), "--out", out], capture_output=True, text=True)
                wall = time.perf_counter() - t0
                assert r.returncode == 0, r.stdout + r.stderr
                s = json.load(open(os.path.join(out, "summary.json")))
                print(f"dask LocalCluster {w} worker(s): {s['units_per_second']:7.2f} units/s  (tasks {s['seconds']:6.1f} s; "
                      f"with cluster start and files {wall:6.1f} s: {a.units / wall:6.2f} units/s)")
        import strapcal

        n = a.mc_trials or a.units
        nb = max(1, n // 5)
        t0 = time.process_time(), time.perf_counter()
        for seed in range(1, nb + 1):
            strapcal.calibrate(strapcal.simulate(procedure="best6", imu="paper-fog", seed=seed, dwell_s=a.dwell))
        wall = time.perf_counter() - t0[1]
        print(f"Monte Carlo, Python loop simulate()+calibrate() (baseline): {nb / wall:7.2f} trials/s ({nb} trials)")
        for j in cores:
            t1 = time.perf_counter()
            s = strapcal.calibrate_many(manifest(n, a.dwell), jobs=j)
            wall = time.perf_counter() - t1
            assert s["passed"] == n
            e = s["truth_errors"]["gyro_sf_error_sigma_x"]
            print(f"Monte Carlo, calibrate_many jobs={j}: {n / wall:7.2f} trials/s ({n} trials; gyro x scale-factor "
                  f"error rms {e['rms']:.2f} sigma)")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"load average {load()}")


if __name__ == "__main__":
    main()
