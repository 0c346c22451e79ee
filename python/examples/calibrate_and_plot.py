#!/usr/bin/env python3
"""Notebook-style walk-through (each `# %%` is a cell in Jupyter or VS Code): simulate a FOG IMU on
the best6 procedure, calibrate it with the paper's norm iteration, compare with the truth, and plot
the convergence and the Allan deviation with matplotlib. Figures go to --out (PNG).

    PYTHONPATH=build/python /usr/bin/python3 python/examples/calibrate_and_plot.py --out figures/
"""
# %% Setup
import argparse
import os

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")  # files, no window: works on a server
import matplotlib.pyplot as plt
import numpy as np

import strapcal

parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
parser.add_argument("--out", default="figures", help="folder for the PNG figures")
parser.add_argument("--seed", type=int, default=1, help="simulation seed (truth and noise)")
parser.add_argument("--dwell", type=float, default=300, help="static dwell per position (s)")
args = parser.parse_args()
os.makedirs(args.out, exist_ok=True)

# %% Simulate a session with known truth (counts out, like the real unit)
sim = strapcal.simulate(procedure="best6", imu="paper-fog", seed=args.seed, dwell_s=args.dwell)
print(sim, "rate", sim.session.sample_rate_hz, "Hz")
df = sim.to_pandas()  # t (s), gx..az (counts)
print(df.describe().loc[["mean", "std"]])

# %% Calibrate: the paper's norm iteration, then the LM norm fit
it = strapcal.calibrate(sim, method="norm-iterative")
lm = strapcal.calibrate(sim, method="norm-lm")
print(it.report(full=False))

# %% Against the truth: errors in ppm and in reported sigma
truth = sim.truth
for s in ("gyro", "accel"):
    est = lm.__getattribute__(s)
    k_true = np.abs(truth[s]["scale_factor"])
    ppm = (np.abs(est["scale_factor"]) / k_true - 1) * 1e6
    sig = (np.abs(est["scale_factor"]) - k_true) / est["scale_factor_sd"]
    print(f"{s}: scale-factor error {np.round(ppm, 2)} ppm = {np.round(sig, 2)} sigma")
print(strapcal.compare([it, lm], labels=["iterative", "lm"], truth=sim).table())

# %% Convergence of the norm iteration: lambda -> 1, rms norm error -> noise
fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex="col")
for col, s in enumerate(("gyro", "accel")):
    tr = it.trace(s)
    k = np.arange(1, len(tr["rms_norm_error"]) + 1)
    axes[0, col].semilogy(k, np.abs(tr["lambda"] - 1) + 1e-18, marker="o")
    axes[0, col].set_title(f"{s}: |lambda - 1| per axis")
    axes[1, col].semilogy(k, tr["rms_norm_error"], marker="o")
    axes[1, col].set_ylabel("rms |u| - R (" + ("rad/s" if s == "gyro" else "m/s^2") + ")")
    axes[1, col].set_xlabel("iteration")
    axes[1, col].xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
fig.tight_layout()
fig.savefig(os.path.join(args.out, "convergence.png"), dpi=120)

# %% Allan deviation of the calibrated gyro rates (rad/s -> deg/h), with 1-sigma bounds
si = lm.apply(sim)  # t (s), gyro (rad/s), accel (m/s^2)
label, t0, t1 = sim.session.positions[0]
sel = (si["t"] >= t0) & (si["t"] < t1)  # one static dwell
curves = strapcal.allan(si["gyro"][sel], rate_hz=sim.session.sample_rate_hz, names=["gx", "gy", "gz"])
deg_h = 180 / np.pi * 3600
fig, ax = plt.subplots(figsize=(7, 5))
for c in curves:
    ax.loglog(c["tau_s"], c["adev"] * deg_h, label=c["name"])
    ax.fill_between(c["tau_s"], c["adev_low"] * deg_h, c["adev_high"] * deg_h, alpha=0.2)
    n = c["terms"]["white_noise_density"]["value"]  # rad/s/sqrt(Hz) = rad/sqrt(s)
    print(f"{c['name']}: angle random walk {n * 180 / np.pi * 60:.4g} deg/sqrt(h)")
ax.set_xlabel("tau (s)")
ax.set_ylabel("Allan deviation (deg/h)")
ax.set_title(f"gyros at rest ({label}), seed {args.seed}")
ax.grid(True, which="both", alpha=0.3)
ax.legend()
fig.tight_layout()
fig.savefig(os.path.join(args.out, "allan.png"), dpi=120)
print("figures:", os.path.join(args.out, "convergence.png"), os.path.join(args.out, "allan.png"))
