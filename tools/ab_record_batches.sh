#!/usr/bin/env bash
# A/B of record batches (BENCHMARKS.md "Record batches"): alternating distributed runs
# of one build with ASESIM_RECORD_BATCH_STEPS = each K, three rounds, us/step of each.
# Usage: tools/ab_record_batches.sh [K ...]   (default: 0 1 8 32)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
ks=("$@")
[ ${#ks[@]} -eq 0 ] && ks=(0 1 8 32)
out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT
for rep in 1 2 3; do
    for s in oscillator f16_missiles_on f16_complete; do
        for k in "${ks[@]}"; do
            r=$(ASESIM_RECORD_BATCH_STEPS=$k target/release/asesim run "configs/scenarios/$s.toml" \
                --no-foxglove --out "$out/$s-$k.mcap" 2>&1 | grep -o '([0-9.]* us/step' | tr -d '(')
            echo "round $rep  $s  K=$k  $r"
        done
    done
done
