#!/usr/bin/env bash
# Runs one asesim scenario on this machine: every node, the coordinator and the
# recorder as separate processes over zenoh on loopback (or all in one process with
# --in-process), and prints a summary.
#
#   ./launch.sh [SCENARIO.toml] [--out FILE.mcap] [--realtime X] [--in-process] [--run-id ID] [--foxglove]
#
# With no SCENARIO it runs the project's default scenario. Recordings go to
# recordings/ unless --out says otherwise. Builds in release mode first if needed.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
default="$root/configs/scenarios/oscillator.toml"

scenario=""
args=()
while [ $# -gt 0 ]; do
  case "$1" in
    -h|--help)
      sed -n '2,9p' "$0" | sed 's/^# \{0,1\}//'
      exit 0 ;;
    --out|--realtime|--run-id|--out-dir|--hang-timeout-s)
      [ $# -ge 2 ] || { echo "launch.sh: $1 needs a value" >&2; exit 2; }
      args+=("$1" "$2"); shift 2 ;;
    --in-process|--foxglove)
      args+=("$1"); shift ;;
    -*)
      echo "launch.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
    *)
      [ -z "$scenario" ] || { echo "launch.sh: more than one scenario given" >&2; exit 2; }
      scenario="$1"; shift ;;
  esac
done
scenario="${scenario:-$default}"
case " ${args[*]:-} " in
  *" --out-dir "*) ;;
  *) args+=(--out-dir "$root/recordings") ;;
esac

# cargo decides whether anything needs rebuilding; quiet when nothing does.
(cd "$root" && cargo build --release --workspace --bins --quiet)

target="${CARGO_TARGET_DIR:-$root/target}"
exec "$target/release/asesim" run "$scenario" "${args[@]}"
