#!/usr/bin/env bash
# Times `strapcal simulate --procedure cube24` (300 s dwells at 200 Hz: 1.49 M
# samples of 6 channels, a 61 MB CSV) for the nav-fog, paper-fog and mems IMUs:
# best, median and worst wall time of REPS runs, best user and system time, peak memory.
#
#   bash bench/simulate.sh [BUILD] [REPS]            (default: build 5)
#   BASELINE=/path/to/older/strapcal bash bench/simulate.sh build 5
#
# With BASELINE set, the same runs of that binary are timed in the same session
# (interleaved, so both see the same machine load) and its output is checked to
# be byte-identical. The machine is shared: look at the load average printed first.
set -euo pipefail
BUILD=${1:-build}
REPS=${2:-5}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
echo "load average: $(cut -d' ' -f1-3 /proc/loadavg), $(nproc) cores"

# run BIN IMU DIR: appends "wall user peak_kib sys" to DIR/times
run() {
  /usr/bin/time -f "%e %U %M %S" -o "$3/t1" "$1" simulate --procedure cube24 --imu "$2" --dwell 300 --rate 200 \
    --seed 1 --quiet --force --out "$3/o"
  cat "$3/t1" >> "$3/times"
}
summary() {  # summary NAME DIR
  sort -n "$2/times" | awk -v name="$1" '{w[NR] = $1; if (NR == 1 || $2 < u) u = $2; if (NR == 1 || $4 < s) s = $4
      if ($3 > m) m = $3}
    END {printf "%s: wall best %.2f s, median %.2f s, worst %.2f s; user best %.2f s, sys best %.2f s; peak %d KiB (%d runs)\n",
         name, w[1], w[int((NR + 1) / 2)], w[NR], u, s, m, NR}'
}

for imu in nav-fog paper-fog mems; do
  mkdir -p "$out/new" "$out/old"
  : > "$out/new/times"
  : > "$out/old/times"
  for ((r = 0; r < REPS; r++)); do
    run "$BUILD/strapcal" "$imu" "$out/new"
    [ -n "${BASELINE:-}" ] && run "$BASELINE" "$imu" "$out/old"
  done
  n=$(($(wc -l < "$out/new/o/imu.csv") - 1))
  echo "simulate cube24 x 300 s at 200 Hz, imu $imu: $n samples, $(du -h "$out/new/o/imu.csv" | cut -f1) CSV"
  summary "  strapcal" "$out/new"
  if [ -n "${BASELINE:-}" ]; then
    summary "  baseline" "$out/old"
    for f in imu.csv truth.json session.json; do
      cmp -s "$out/new/o/$f" "$out/old/o/$f" || echo "  DIFFERENT $f from the baseline"
    done
  fi
  rm -rf "$out/new" "$out/old"
done
