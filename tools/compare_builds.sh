#!/usr/bin/env bash
# Side-by-side wall time per step of two builds of asesim (e.g. the commit before a
# change and after it), alternating runs so that both see the same machine:
#
#   tools/compare_builds.sh OLD_TARGET_RELEASE_DIR NEW_TARGET_RELEASE_DIR [REPEATS] [SCENARIO...]
#
# Each scenario runs distributed (one process per node) REPEATS times per build, left to
# the scheduler and under `taskset -c 0` (every process on cpu 0), and the median
# us/step of the coordinator's summary is printed. Run it from the repository root.
set -euo pipefail
old="$1"; new="$2"; reps="${3:-3}"; shift 3 || shift $#
scenarios=("$@")
[ ${#scenarios[@]} -gt 0 ] || scenarios=(configs/scenarios/oscillator.toml configs/scenarios/f16_missiles_on.toml configs/scenarios/f16_complete.toml)
tmp="$(mktemp -d)"; trap 'rm -rf "$tmp"' EXIT
us() { grep -oE '\(([0-9.]+) us/step' | grep -oE '[0-9.]+' | head -1; }
median() { sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
printf '%-44s %-10s %12s %12s %8s\n' scenario placement old_us_step new_us_step old/new
for s in "${scenarios[@]}"; do
  for place in scheduler cpu0; do
    : > "$tmp/old"; : > "$tmp/new"
    for _ in $(seq "$reps"); do
      for b in old new; do
        dir="$old"; [ "$b" = new ] && dir="$new"
        pre=(); extra=()
        [ "$place" = cpu0 ] && pre=(taskset -c 0)
        # The new build places its processes itself: ask for none, so that the
        # taskset (or the scheduler) decides, as for the old build.
        [ "$b" = new ] && extra=(--cpus none)
        "${pre[@]}" "$dir/asesim" run "$s" --out "$tmp/x.mcap" "${extra[@]}" 2>&1 | us >> "$tmp/$b" || true
      done
    done
    o=$(median < "$tmp/old"); n=$(median < "$tmp/new")
    printf '%-44s %-10s %12s %12s %8.2f\n' "$s" "$place" "$o" "$n" "$(echo "$o / $n" | bc -l)"
  done
done
