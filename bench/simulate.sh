#!/usr/bin/env bash
# Times `strapcal simulate` on cube24 x 300 s at 200 Hz (1.44 M samples of 6
# channels, CSV written) and reports wall time and peak memory.
set -euo pipefail
BUILD=${1:-build}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
for imu in paper-fog mems; do
  /usr/bin/time -f "%e s wall, %M KiB peak" "$BUILD/strapcal" simulate --procedure cube24 --imu "$imu" \
    --dwell 300 --rate 200 --seed 1 --quiet --out "$out/$imu" 2> "$out/time.txt"
  n=$(($(wc -l < "$out/$imu/imu.csv") - 1))
  echo "simulate cube24 x 300 s at 200 Hz, imu $imu: $n samples, $(du -h "$out/$imu/imu.csv" | cut -f1) CSV, $(tail -1 "$out/time.txt")"
done
