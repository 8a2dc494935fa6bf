#!/bin/bash
# Several asesim builds on one scenario in-process, side by side: in each round every build
# in turn, nothing recorded (the in-process line of `asesim bench`: the run with a sink that
# keeps nothing, construction excluded) and recorded (`asesim run --in-process`, the wall per
# step it prints, every channel written as the build writes it). Then the medians per build.
# Builds older than the `--min-wall-s` bench (e.g. b300af0) time one run of their own
# `--steps-in-process`; the script picks whichever the build has.
#
#   tools/bench_inprocess_builds.sh 5 configs/scenarios/f16_complete.toml \
#       old=/tmp/b300af0/target/release/asesim new=target/release/asesim
#
# Each build's `asesim bench` is stopped once its in-process line is out (the distributed
# part is not wanted here). Run it from the repository's root.
set -u
rounds=$1
scen=$2
shift 2
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
for r in $(seq 1 "$rounds"); do
  for lb in "$@"; do
    l=${lb%%=*}
    b=${lb#*=}
    f=$out/bench.txt
    : > "$f"
    if "$b" bench --help | grep -q -- --steps-in-process; then
      setsid "$b" bench --scenario "$scen" --steps-in-process 3000 --steps 1 --pings 1 > "$f" 2>&1 &
    else
      setsid "$b" bench --scenario "$scen" --min-wall-s 1 --steps 1 --pings 1 --cpus none > "$f" 2>&1 &
    fi
    pid=$!
    for _ in $(seq 1 1200); do
      grep -q "^in-process:" "$f" && break
      sleep 0.05
    done
    kill -- -"$pid" 2>/dev/null
    wait "$pid" 2>/dev/null
    nr=$(grep -m1 "^in-process:" "$f" | grep -oE "[0-9.]+ us/step" | grep -oE "^[0-9.]+")
    rec=$("$b" run --in-process "$scen" --out "$out/rec.mcap" 2>&1 | grep -oE "\([0-9.]+ us/step" | grep -oE "[0-9.]+")
    echo "round $r  $l  nothing recorded ${nr:-?} us/step  recorded ${rec:-?} us/step" | tee -a "$out/all.txt"
  done
done
echo
echo "medians over $rounds rounds (us/step, wall):"
for lb in "$@"; do
  l=${lb%%=*}
  python3 - "$out/all.txt" "$l" <<'PY'
import re, statistics, sys
rows = [ln.split() for ln in open(sys.argv[1]) if ln.split()[2] == sys.argv[2]]
nr = [float(r[5]) for r in rows if r[5] != "?"]
rec = [float(r[8]) for r in rows if r[8] != "?"]
med = lambda v: f"{statistics.median(v):8.2f}" if v else "       ?"
print(f"  {sys.argv[2]:<12} nothing recorded {med(nr)}   recorded {med(rec)}")
PY
done
