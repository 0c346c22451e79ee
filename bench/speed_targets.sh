#!/usr/bin/env bash
# Every figure of issue 17's speed table in one run, each with its target:
#   reader into memory and streaming (1 M lines x 7 columns, per core and one
#   thread per core, numpy.loadtxt beside it), `allan` whole process on 10 M
#   samples, ADEV computing of 10 M samples, `simulate cube24 nav-fog`, the
#   Xsens `calibrate` end to end, and the peak memory of that calibration.
#
#   bash bench/speed_targets.sh BUILD [BASELINE_BIN] [REPS]      (REPS default 5)
#
# BUILD is a build directory (strapcal, bench/reader_benchmark,
# bench/allan_benchmark, test_data). With BASELINE_BIN (an older strapcal, e.g.
# /work/main/build/strapcal) each command is also run with it, alternately, so
# both see the same load, and the outputs are compared byte for byte; its
# benchmarks are run too when BASELINE_BIN's directory has them. Wall time and
# CPU time (user + sys) are the best of REPS runs; the load average is printed
# beside each figure. A target is judged on the best wall time (the reader: on
# MB/s of one thread). ALLAN_CSV=FILE reuses a 10 M sample `t,gz` file instead
# of writing one (about 15 s with awk). ONLY=reader,allan,adev,simulate,xsens
# runs only the figures named (default all).
set -euo pipefail
BUILD=$(cd "${1:?usage: speed_targets.sh BUILD [BASELINE_BIN] [REPS]}" && pwd)
BASE=${2:-}
REPS=${3:-5}
NEW="$BUILD/strapcal"
[ -x "$NEW" ] || { echo "no $NEW" >&2; exit 2; }
[ -z "$BASE" ] || [ -x "$BASE" ] || { echo "no $BASE" >&2; exit 2; }
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
load() { cut -d' ' -f1-3 /proc/loadavg; }
echo "speed targets of issue 17: $(nproc) cores, load $(load), $(date -u '+%Y-%m-%d %H:%M UTC')"
echo "  new: $NEW"
[ -n "$BASE" ] && echo "  baseline: $BASE"

# timed NAME BIN ARGS...: one run, appends "wall cpu peak_kib" to $out/NAME.times
timed() {
  local name=$1
  shift
  /usr/bin/time -f "%e %U %S %M" -o "$out/t1" "$@" > stdout 2> stderr || {
    echo "FAILED: $*" >&2
    cat stderr >&2
    return 1
  }
  awk '{printf "%s %.3f %s\n", $1, $2 + $3, $4}' "$out/t1" >> "$out/$name.times"
}
# best NAME TARGET_S: "best wall, best CPU, peak" and the verdict
best() {
  sort -n "$out/$1.times" | awk -v name="$1" -v target="$2" -v load="$(load)" '
    {w[NR] = $1; if (NR == 1 || $2 < c) c = $2; if ($3 > m) m = $3}
    END {printf "  %-9s wall best %.3f s (median %.3f), CPU best %.3f s, peak %d KiB, %d runs, load %s", name, w[1],
         w[int((NR + 1) / 2)], c, m, NR, load
         if (target != "") printf "  [target <= %s s: %s]", target, (w[1] <= target ? "met" : "NOT met")
         printf "\n"}'
}
# figure TITLE TARGET_S ARGS...: REPS alternate runs of the new binary and the baseline
figure() {
  local title=$1 target=$2
  shift 2
  echo "$title"
  rm -f "$out/new.times" "$out/baseline.times"
  for ((r = 0; r < REPS; r++)); do
    (cd "$out/new" && timed new "$NEW" "$@")
    [ -n "$BASE" ] && (cd "$out/old" && timed baseline "$BASE" "$@")
  done
  best new "$target"
  [ -n "$BASE" ] && best baseline "$target"
  return 0
}
# same FILE...: the outputs of the last runs of both binaries are byte-identical
same() {
  [ -n "$BASE" ] || return 0
  for f in "$@"; do
    if cmp -s "$out/new/$f" "$out/old/$f"; then echo "  $f: byte-identical to the baseline's"
    else echo "  $f: DIFFERENT from the baseline's"; fi
  done
}
mkdir -p "$out/new" "$out/old"
ONLY=${ONLY:-}
want() { [ -z "$ONLY" ] || [[ ",$ONLY," == *",$1,"* ]]; }

if want reader; then
# 1. The reader (bench/reader_benchmark): into memory (ReadCsvThreads) and streaming (StreamCsv),
#    /1 = one thread (the per-core figure), /0 = one per core; numpy.loadtxt in the same run.
echo "reader, 1 M lines x 7 columns (46 MB CSV); target: into memory >= 400 MB/s per core (ReadCsvThreads/1000000/1)"
bench() {  # bench LABEL BINARY
  "$2" --benchmark_filter='BM_StreamCsv|BM_ReadCsvThreads|BM_NumpyLoadtxt' --benchmark_repetitions=3 \
    --benchmark_report_aggregates_only=false 2> /dev/null | grep '^BM_' | grep -v '_mean\|_median\|_stddev\|_cv' |
    awk -v label="$1" '{rate = ""; for (i = 1; i <= NF; i++) if ($i ~ /bytes_per_second=/) rate = $i
      sub("bytes_per_second=", "", rate); key = $1; if (!(key in best) || rate + 0 > best[key] + 0) best[key] = rate
      if (!(key in order)) {order[key] = ++n; keys[n] = key}}
      END {for (i = 1; i <= n; i++) printf "  %-9s %-48s best of 3: %s\n", label, keys[i], best[keys[i]]}' |
    tee -a "$out/bench.txt"
}
bench new "$BUILD/bench/reader_benchmark"
echo "  (load $(load))"
if [ -n "$BASE" ] && [ -x "$(dirname "$BASE")/bench/reader_benchmark" ]; then
  bench baseline "$(dirname "$BASE")/bench/reader_benchmark"
  echo "  (load $(load))"
fi
awk '$1 == "new" && $2 == "BM_ReadCsvThreads/1000000/1/process_time" {v = $NF + 0
  printf "  into memory, one thread: %s MB/s [target >= 400: %s]\n", v, (v >= 400 ? "met" : "NOT met")}' "$out/bench.txt"
fi

if want allan; then
# 2. allan, whole process, 10 M samples `t,gz` (the file the integrator's baseline used).
csv=${ALLAN_CSV:-}
if [ -z "$csv" ]; then
  csv="$out/allan10m.csv"
  awk 'BEGIN{srand(3); print "t,gz"; for(i=0;i<10000000;i++) printf "%.3f,%.7f\n", i*0.001, 0.0001+0.00003*(rand()-0.5)}' > "$csv"
fi
figure "allan, whole process, 10 M samples ($(du -m "$csv" | cut -f1) MB CSV), octave tau" 0.40 \
  allan "$csv" --out allan.json --force --quiet
same allan.json stdout
fi

if want adev; then
# 3. ADEV computing alone (bench/allan_benchmark, 1 channel of 10 M samples, octave tau, all threads).
echo "ADEV computing, 10 M samples, octave tau; target <= 0.10 s (BM_AllanOctave/10000000/1, real time)"
"$BUILD/bench/allan_benchmark" --benchmark_filter='BM_AllanOctave/10000000/1/|BM_NaiveLoop' --benchmark_repetitions=3 \
  2> /dev/null | grep -E '^BM_.*(_min|_max)' | sed 's/^/  /'
echo "  (load $(load))"
fi

if want simulate; then
# 4. simulate cube24 nav-fog as in issue 17 (300 s dwells at 200 Hz: 1.49 M samples, 61 MB).
figure "simulate --procedure cube24 --imu nav-fog --dwell 300 --rate 200 --seed 1" 0.8 \
  simulate --procedure cube24 --imu nav-fog --dwell 300 --rate 200 --seed 1 --quiet --force --out sim
same sim/imu.csv sim/truth.json sim/session.json
fi

if want xsens; then
# 5. The Xsens pair, calibrate end to end (the peak memory is the table's memory row).
X="$BUILD/test_data/imu_tk_xsens"
figure "calibrate the Xsens pair (imu_tk, 2 x 51175 samples), end to end" 0.03 \
  calibrate "$X/xsens_acc.mat" "$X/xsens_gyro.mat" --gravity 9.81744 --out result.json --force
same result.json
fi

echo "memory: calibrate's peak above holds the whole recording (56 B a sample); detect streams a recording file (flat peak, docs/detect.md#memory)"
