#!/usr/bin/env python3
"""A production batch on a Dask cluster: each unit is one task that calls strapcal.calibrate_many
on a one-unit manifest (the same library path as `strapcal batch`), so a failing unit is a row of
the summary, never a lost batch. The client writes units/SERIAL.json (or .failure.json),
summary.csv and summary.json to --out; workers need only the module and read access to the data.

    # N simulated best6 FOG units on a LocalCluster of this machine (truth known):
    PYTHONPATH=build/python /usr/bin/python3 python/examples/dask_batch.py --units 100 --workers 2 --out batch/
    # the same on a running cluster (its scheduler's address), or a manifest of real units:
    python3 dask_batch.py --scheduler tcp://10.0.0.5:8786 --manifest /shared/batch/manifest.json --out batch/

docs/python.md ("On a cluster") says what the workers need.
"""
import argparse
import json
import os
import sys
import time


def calibrate_one(manifest_text, base_dir):
    """Runs on a worker: one unit, one thread. Returns (summary row, result or failure JSON)."""
    import strapcal

    s = strapcal.calibrate_many(json.loads(manifest_text), jobs=1, base_dir=base_dir)
    return s["units"][0], s.results[0]


def one_unit_manifests(args):
    """One manifest text per unit, and the directory relative paths are taken from."""
    if args.manifest:
        with open(args.manifest, encoding="utf-8") as f:
            m = json.load(f)
        if "simulate_units" in m:
            sys.exit("dask_batch.py: give the units as a \"units\" list (simulate_units: use --units N)")
        head = {k: v for k, v in m.items() if k != "units"}
        base = os.path.dirname(os.path.abspath(args.manifest))
        return [json.dumps({**head, "units": [u]}) for u in m.get("units", [])], base
    head = {"format": "strapcal-batch", "version": 1,
            "defaults": {"simulate": {"procedure": args.procedure, "imu": args.imu, "dwell_s": args.dwell}},
            "limits": {"max_gyro_bias_degph": args.max_gyro_bias_degph}}
    width = len(str(args.units))
    units = [{"serial": f"SIM-{i + 1:0{width}d}", "simulate": {"seed": args.first_seed + i}}
             for i in range(args.units)]
    return [json.dumps({**head, "units": [u]}) for u in units], os.getcwd()


def main():
    p = argparse.ArgumentParser(description="Calibrate a batch of units on a Dask cluster")
    p.add_argument("--scheduler", help="address of a running Dask scheduler (default: a LocalCluster here)")
    p.add_argument("--workers", type=int, default=os.cpu_count(), help="LocalCluster worker processes")
    p.add_argument("--manifest", help="a strapcal-batch manifest with a \"units\" list (paths the workers can read)")
    p.add_argument("--units", type=int, default=10, help="simulated units, without --manifest")
    p.add_argument("--first-seed", type=int, default=1)
    p.add_argument("--procedure", default="best6")
    p.add_argument("--imu", default="paper-fog")
    p.add_argument("--dwell", type=float, default=300, help="static dwell per position (s)")
    p.add_argument("--max-gyro-bias-degph", type=float, default=5.0, help="limit of the simulated units (deg/h)")
    p.add_argument("--out", required=True, help="output directory (summary.csv, summary.json, units/)")
    args = p.parse_args()

    import pandas as pd
    from distributed import Client, LocalCluster

    manifests, base = one_unit_manifests(args)
    cluster = None
    if args.scheduler:
        client = Client(args.scheduler)
    else:
        cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    try:
        nworkers = len(client.scheduler_info()["workers"])
        t0 = time.perf_counter()
        futures = client.map(calibrate_one, manifests, base_dir=base, pure=False)
        done = client.gather(futures)
        seconds = time.perf_counter() - t0
    finally:
        client.close()
        if cluster is not None:
            cluster.close()

    units_dir = os.path.join(args.out, "units")
    os.makedirs(units_dir, exist_ok=True)
    rows = []
    for row, result in done:
        ok = row["status"] == "converged"
        path = os.path.join(units_dir, row["serial"] + (".json" if ok else ".failure.json"))
        with open(path, "w", encoding="utf-8") as f:
            f.write(result)
        row["result"] = path
        rows.append(row)
    flat = [{**{k: v for k, v in r.items() if k != "metrics"}, **r["metrics"]} for r in rows]
    for r in flat:
        r["failed_checks"] = "; ".join(r["failed_checks"])
        r["notes"] = "; ".join(r["notes"])
    df = pd.DataFrame(flat)
    front = ["serial", "verdict", "status", "message", "failed_checks"]
    df = df[front + [c for c in df.columns if c not in front]]
    df.to_csv(os.path.join(args.out, "summary.csv"), index=False)
    counts = df["verdict"].value_counts().to_dict()
    summary = {"format": "strapcal-dask-batch-summary", "version": 1, "units_total": len(rows),
               "passed": counts.get("pass", 0), "failed": counts.get("fail", 0), "errors": counts.get("error", 0),
               "workers": nworkers, "seconds": seconds, "units_per_second": len(rows) / seconds, "units": rows}
    with open(os.path.join(args.out, "summary.json"), "w", encoding="utf-8") as f:
        json.dump(summary, f, indent=1)
    print(f"dask batch: {len(rows)} units: {summary['passed']} pass, {summary['failed']} fail, "
          f"{summary['errors']} error; {seconds:.2f} s on {nworkers} workers ({len(rows) / seconds:.2f} units/s)")
    return 0 if summary["passed"] == len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
