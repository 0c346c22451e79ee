#!/usr/bin/env bash
# Checksums of `strapcal simulate` outputs over every procedure and IMU preset
# and a range of options, one line per run: "name sha(imu.csv) sha(truth.json)
# sha(session.json)" (first 16 hex digits of each sha256). The files for a given
# seed must not change (the demo and the tests depend on them): run this with
# the binary before and after a change and diff the two lists.
#
#   scripts/simulate_checksums.sh OLD/strapcal old.txt
#   scripts/simulate_checksums.sh build/strapcal new.txt && diff old.txt new.txt
set -euo pipefail
BIN=$1; OUT=$2
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
cat > "$tmp/proc.json" <<'J'
{"name": "my6", "steps": [
  {"static": "ENU", "duration_s": 30},
  {"static": {"quaternion": [0.9239, 0.3827, 0, 0]}, "label": "tilt45"},
  {"static": {"euler_deg": [30, 0, 0]}},
  {"rotate": {"start": "NUE", "axis": "U", "frame": "nav", "rate_deg_s": 10, "turns": 2}},
  {"rotate": {"start": "ENU", "axis": "x", "frame": "body", "rate_deg_s": -15, "turns": 1.5}}]}
J
# IMUs of the other output paths: no quantization (4-decimal text), and steps other than 1 count.
cat > "$tmp/analog.json" <<'J'
{"name": "analog", "gyro": {"scale_factor": [1e5, -1e5, 1.2e5], "bias": [3.5, -2, 0.25],
  "white_noise_density": [1e-5, 1e-5, 2e-5], "bias_instability": [1e-6, 1e-6, 1e-6],
  "random_walk": [1e-7, 2e-7, 1e-7], "quantization_counts": [0, 0, 0]},
 "accel": {"scale_factor": [2000, 2000, -2100], "bias": [-10, 5, 1.5], "second_order": [1e-4, 0, -1e-4],
  "white_noise_density": [1e-4, 1e-4, 1e-4], "random_walk": [1e-5, 0, 1e-5], "quantization_counts": [0, 0, 0]}}
J
cat > "$tmp/steps.json" <<'J'
{"name": "steps", "gyro": {"scale_factor": [650, 650, -640], "bias": [1, 2, 3], "white_noise_density": [1e-6, 1e-6, 1e-6],
  "quantization_counts": [0.5, 2, 1]},
 "accel": {"scale_factor": [1900, 1900, 1900], "bias": [0, 0, 0], "white_noise_density": [1e-5, 1e-5, 1e-5],
  "quantization_counts": [0.25, 0.25, 0.25]}}
J
: > "$OUT"
run() { local name=$1; shift; "$BIN" simulate --quiet --out "$tmp/o" "$@" >/dev/null; 
  echo "$name $(cd "$tmp/o" && sha256sum imu.csv truth.json session.json | awk '{printf "%s ", substr($1,1,16)}')" >> "$OUT"; rm -rf "$tmp/o"; }
for p in classic6 best6 paper-table3 cube24 paper24 tilted12 polar6 rate; do
  for imu in paper-fog nav-fog tactical-fog mems; do
    for seed in 1 7; do run "$p/$imu/$seed" --procedure $p --imu $imu --seed $seed --dwell 20; done
  done
done
run json/mems/3 --procedure "$tmp/proc.json" --imu mems --seed 3 --dwell 10
run json/nav/4 --procedure "$tmp/proc.json" --imu nav-fog --seed 4 --dwell 10 --temperature --placement-error-deg 1
run best6/paper/temp --procedure best6 --imu paper-fog --seed 5 --dwell 60 --temperature --rate 100
run best6/mems/1000 --procedure best6 --imu mems --seed 2 --dwell 30 --rate 1000 --latitude -33 --height 5
run rate/tac/lat --procedure rate --imu tactical-fog --seed 9 --dwell 15 --turn-rate-deg-s 30 --turns 3 --gravity 9.8
run cube24/nav-fog/1 --procedure cube24 --imu nav-fog --seed 1
run cube24/mems/2 --procedure cube24 --imu mems --seed 2
run paper24/paper/1full --procedure paper24 --imu paper-fog --seed 1
run analog/best6 --procedure best6 --imu "$tmp/analog.json" --seed 5 --dwell 20 --temperature
run steps/rate --procedure rate --imu "$tmp/steps.json" --seed 6 --dwell 20
# Turn procedures, increments and the consumer preset (stop 26).
for p in sys19 hand-sequence; do
  for imu in nav-fog tactical-fog mems; do run "$p/$imu/inc" --procedure $p --imu $imu --seed 3 --output increments; done
  run "$p/nav-fog/rates" --procedure $p --imu nav-fog --seed 4
done
run best6/consumer/1 --procedure best6 --imu consumer --seed 1 --dwell 20
run best6/nav/inc --procedure best6 --imu nav-fog --seed 2 --dwell 20 --output increments
