#!/usr/bin/env bash
# The acceptance grid of issue 20 (docs/theory.md §15.6): rms z and RMS error
# over the bound for best6, cube24 and paper24 at 30/120/300/600 s dwells, with
# nav-fog and paper-fog (both triads, norm-lm; m6, and m9 on paper24 whose
# tilted positions see the non-orthogonality) and the mems accelerometers
# (second-order terms: m12q by norm-lm on paper24, known-attitude second-order
# on cube24; best6 cannot see them: m6 there, with the preset's K2 and misalignment
# spreads carried in sigma and in the bound, docs/theory.md §15.9 (64)-(66)).
# At the end, the table of RMS error over the bound of the TRUE noise model
# (docs/theory.md §15.8): GLS (independent positions; GLS with the true covariance),
# and [noise alone X] where the model leaves out terms that bound holds (§15.9 (66)).
#   bash bench/correlated_sigma_grid.sh [BUILD] [TRIALS] [IMUS...]   (default: build 200 nav-fog paper-fog mems)
#   NOISE=correlated|prior|rests (--position-noise of the GLS run; default correlated) and
#   RATE=HZ (output rate, default 10) in the environment; PROCS="best6 cube24 paper24" and
#   DWELLS="30 120 300 600" narrow the grid.
set -euo pipefail
BUILD=${1:-build}
TRIALS=${2:-200}
shift $(( $# > 2 ? 2 : $# ))
IMUS=${*:-nav-fog paper-fog mems}
NOISE=${NOISE:-correlated}
RATE=${RATE:-10}
PROCS=${PROCS:-best6 cube24 paper24}
DWELLS=${DWELLS:-30 120 300 600}
STUDY=$BUILD/bench/correlated_sigma_study
ROWS=$(mktemp)
trap 'rm -f "$ROWS"' EXIT
for imu in $IMUS; do
  for proc in $PROCS; do
    method=norm-lm
    if [ "$imu" = mems ]; then
      sensor=accel; model=m12q
      [ "$proc" = cube24 ] && { method=known-attitude; model=second-order; }
      [ "$proc" = best6 ] && model=m6
    else
      sensor=both; model=m6; [ "$proc" = paper24 ] && model=m9
    fi
    for dwell in $DWELLS; do
      "$STUDY" "$imu" "$proc" "$dwell" "$TRIALS" "$method" "$sensor" "$model" "$RATE" "$NOISE" | tee -a "$ROWS"
    done
  done
done
echo
echo "RMS error / bound of the TRUE noise model: GLS (independent; GLS with the true covariance)"
echo "| IMU | design | method | dwell (s) | trials | gyro | accel |"
echo "|---|---|---|---|---|---|---|"
grep '^| ' "$ROWS"
