#!/usr/bin/env bash
# The acceptance grid of issue 20 (docs/theory.md §15.6): rms z and RMS error
# over the bound for best6, cube24 and paper24 at 30/120/300/600 s dwells, with
# nav-fog and paper-fog (both triads, norm-lm m6) and the mems accelerometers
# (m12q; best6 cannot fit m12q and is run with m6).
#   bash bench/correlated_sigma_grid.sh [BUILD] [TRIALS]     (default: build 200)
set -euo pipefail
BUILD=${1:-build}
TRIALS=${2:-200}
STUDY=$BUILD/bench/correlated_sigma_study
for imu in nav-fog paper-fog; do
  for proc in best6 cube24 paper24; do
    for dwell in 30 120 300 600; do "$STUDY" "$imu" "$proc" "$dwell" "$TRIALS" norm-lm both m6; done
  done
done
for proc in best6 cube24 paper24; do
  model=m12q; [ "$proc" = best6 ] && model=m6
  for dwell in 30 120 300 600; do "$STUDY" mems "$proc" "$dwell" "$TRIALS" norm-lm accel "$model"; done
done
