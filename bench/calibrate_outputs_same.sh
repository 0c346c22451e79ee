#!/usr/bin/env bash
# Are a new strapcal's calibration outputs byte-identical to a baseline's?
# The cases of issue 17's rule "results must not change beyond the printed
# digits": the imu_tk Xsens pair (procedure auto: rotation integration, rest
# noise fit), a simulated best6 nav-fog session with --method norm-lm and
# norm-iterative, a cube24 nav-fog session with the gyros by rotation
# integration (on its session windows and on its detected rests;
# --keep-unconverged: nav-fog's motions do not converge in 100 iterations,
# the unconverged estimate is still written and compared), a multi-pose mems
# recording, and `allan` (term fit with sigma) on two recordings.
#
#   bash bench/calibrate_outputs_same.sh BUILD BASELINE_BIN
#
# BUILD holds strapcal and test_data (the Xsens pair). Prints one line per
# output file; exit 1 when any differs.
set -euo pipefail
BUILD=$(cd "${1:?usage: calibrate_outputs_same.sh BUILD BASELINE_BIN}" && pwd)
NEW="$BUILD/strapcal"
BASE=${2:?usage: calibrate_outputs_same.sh BUILD BASELINE_BIN}
X="$BUILD/test_data/imu_tk_xsens"
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
S="$out/sims"
"$BASE" simulate --procedure best6 --imu nav-fog --dwell 60 --seed 3 --quiet --force --out "$S/best6"
"$BASE" simulate --procedure cube24 --imu nav-fog --dwell 30 --seed 4 --quiet --force --out "$S/cube24"
"$BASE" simulate --procedure multi-pose --imu mems --seed 5 --quiet --force --out "$S/mp"
bad=0
check() {  # check NAME FILE...
  local name=$1
  shift
  for f in "$@"; do
    if cmp -s "$out/new/$name/$f" "$out/base/$name/$f"; then echo "  $name $f: byte-identical"
    else echo "  $name $f: DIFFERENT"; bad=1; fi
  done
}
run() {  # run NAME COMMAND ARGS...: both binaries, outputs into their own folder
  local name=$1
  shift
  for who in new base; do
    local bin=$NEW
    [ "$who" = base ] && bin=$BASE
    mkdir -p "$out/$who/$name"
    (cd "$out/$who/$name" && { "$bin" "$@" > stdout.txt 2> stderr.txt; echo "exit $?" >> stderr.txt; })
  done
}
calib() {  # calib NAME ARGS...
  local name=$1
  shift
  run "$name" calibrate "$@" --out result.json --force
  check "$name" result.json stdout.txt stderr.txt
}
calib xsens "$X/xsens_acc.mat" "$X/xsens_gyro.mat" --gravity 9.81744
calib best6-norm-lm "$S/best6" --method norm-lm
calib best6-norm-iterative "$S/best6" --method norm-iterative
calib cube24-rotation-integration "$S/cube24" --method norm-lm --gyro-method rotation-integration --keep-unconverged
calib cube24-detected "$S/cube24/imu.csv" --latitude 43.88 --height 220 --keep-unconverged
calib multi-pose-mems "$S/mp/imu.csv" --latitude 43.88
run allan-best6 allan "$S/best6/imu.csv" --gyro-unit counts --accel-unit counts --out allan.json --force
check allan-best6 allan.json stdout.txt stderr.txt
run allan-rest allan "$S/mp/imu.csv" --gyro-unit counts --accel-unit counts --rest 2 --out allan.json --force
check allan-rest allan.json stdout.txt stderr.txt
exit $bad
