#!/usr/bin/env bash
# asesim bench --scale across three network namespaces (issue 12, item 7): the
# oscillator replicated into N/2 independent copies of two node processes each (mass_b_i
# alone; mass_a_i with coupling_i), the clock and the recorder on h1, every mass_b on h2
# and every mass_a+coupling on h3, so that every hop of every copy crosses from h2 to
# h3 (the layout of tests/multihost.rs, whose namespaces and veth pairs this copies):
#
#   h1 (10.201.12.1, 10.201.13.1): [asesim router], clock, recorder
#   h2 (10.201.12.2) --veth-- h1 : mass_b_1 .. mass_b_K
#   h3 (10.201.13.3) --veth-- h1 : mass_a_i+coupling_i (asesim-node), i = 1..K
#
# Two zenoh layouts:
#   client: every process a zenoh client of `asesim router` on h1 (as the multi-host
#           test): each message goes h2 -> router -> h3 (the router is placed as the
#           run's processes are);
#   peer:   every process a peer listening on its own host's address, connected to the
#           clock; h1 forwards IP between its two links, so gossip meshes the peers and
#           h2 talks to h3 directly (through h1's kernel, no zenoh process in between).
# For each layout it first times the round trip h2 <-> h3 (asesim bench --rtt-connect /
# --pong, 256 B), then each N with and without the recorder; the step time is the clock's
# summary (us/step). Placement: PLACES="none" (left to the scheduler, default) and/or
# "auto" (every process of every namespace on cpu 0, as asesim run's rule on one host).
#
# Needs root and iproute2; every address is inside the namespaces, which are deleted at
# the end (also on error or Ctrl-C). Usage:
#   sudo tools/bench_scale_netns.sh                          # N = 2 8 32, client and peer
#   SCALES="2 8" LAYOUTS=peer RECORDERS=off STEPS=500 tools/bench_scale_netns.sh
set -euo pipefail

ROOT=$(cd "$(dirname "$0")/.." && pwd)
BIN=${BIN:-$ROOT/target/release}
SCALES=${SCALES:-"2 8 32"}
LAYOUTS=${LAYOUTS:-"client peer"}
RECORDERS=${RECORDERS:-"on off"}
PLACES=${PLACES:-"none"}
STEPS=${STEPS:-1000}
PINGS=${PINGS:-2000}
SCENARIO=${SCENARIO:-$ROOT/configs/scenarios/oscillator.toml}

for b in asesim asesim-clock asesim-recorder asesim-node asesim-oscillator; do
    [ -x "$BIN/$b" ] || { echo "$BIN/$b is not built (cargo build --release --workspace --bins)" >&2; exit 1; }
done
[ "$(id -u)" = 0 ] || { echo "needs root (network namespaces)" >&2; exit 1; }

ID=$$
NS1=asesim-sc$ID-h1; NS2=asesim-sc$ID-h2; NS3=asesim-sc$ID-h3
WORK=$(mktemp -d /tmp/asesim-scale-netns.XXXXXX)
PIDS=()

cleanup() {
    for p in "${PIDS[@]:-}"; do
        [ -n "$p" ] && kill "$p" 2>/dev/null || true
    done
    sleep 0.3
    for n in $NS1 $NS2 $NS3; do ip netns del "$n" 2>/dev/null || true; done
    rm -rf "$WORK"
}
trap cleanup EXIT INT TERM

# --- hosts -----------------------------------------------------------------------
for n in $NS1 $NS2 $NS3; do
    ip netns add "$n"
    ip -n "$n" link set lo up
done
for spec in "$NS2 12 2" "$NS3 13 3"; do
    set -- $spec
    peer=$1 net=$2 host=$3
    a=sa$ID$net b=sb$ID$net
    ip link add "$a" type veth peer name "$b"
    ip link set "$a" netns "$NS1"
    ip link set "$b" netns "$peer"
    ip -n "$NS1" addr add "10.201.$net.1/24" dev "$a"
    ip -n "$peer" addr add "10.201.$net.$host/24" dev "$b"
    ip -n "$NS1" link set "$a" up
    ip -n "$peer" link set "$b" up
done
# h1 routes between h2 and h3 (used by the peer layout only; the client layout's
# processes only ever connect to h1's addresses).
ip netns exec "$NS1" sysctl -qw net.ipv4.ip_forward=1
ip -n "$NS2" route add 10.201.13.0/24 via 10.201.12.1
ip -n "$NS3" route add 10.201.12.0/24 via 10.201.13.1

H1A=10.201.12.1; H1B=10.201.13.1; H2=10.201.12.2; H3=10.201.13.3

# in_ns NS PLACE cmd...: only in a subshell (`in_ns ... &` or `$(in_ns ...)`): it execs,
# so that $! is the pid of the command itself (ip netns exec and taskset exec too).
in_ns() {
    local ns=$1 place=$2; shift 2
    if [ "$place" = auto ]; then
        exec ip netns exec "$ns" taskset -c 0 "$@"
    else
        exec ip netns exec "$ns" "$@"
    fi
}

# --- the scenarios ---------------------------------------------------------------
SC=()
for n in $SCALES; do SC+=(--scale "$n"); done
"$BIN/asesim" bench --scenario "$SCENARIO" --colocate mass_a,coupling "${SC[@]}" \
    --write-scale "$WORK" > "$WORK/scales.tsv"
DT=$(awk -F' = ' '/^dt_s/ {print $2; exit}' "$SCENARIO")
T_END=$(python3 -c "print($STEPS * $DT)")
while IFS=$'\t' read -r n path groups; do
    sed -i "s/^t_end_s = .*/t_end_s = $T_END/" "$path"
done < "$WORK/scales.tsv"

cat > "$WORK/client.json5" <<EOF
{ mode: "client", scouting: { multicast: { enabled: false } } }
EOF
cat > "$WORK/peer-h2.json5" <<EOF
{ mode: "peer", listen: { endpoints: ["tcp/$H2:7461"] }, scouting: { multicast: { enabled: false } } }
EOF
cat > "$WORK/peer-h3.json5" <<EOF
{ mode: "peer", listen: { endpoints: ["tcp/$H3:7461"] }, scouting: { multicast: { enabled: false } } }
EOF

RESULTS="$WORK/results.txt"
: > "$RESULTS"
printf '%-7s %-5s %6s %4s %10s %12s %9s\n' layout place procs rec "rtt p50" "dist us/st" "x first" | tee -a "$RESULTS"

# rtt LAYOUT PLACE -> prints the p50 in us
rtt() {
    local layout=$1 place=$2 pong_pid out
    if [ "$layout" = client ]; then
        in_ns "$NS3" "$place" "$BIN/asesim" bench --pong "tcp/$H1B:7447" \
            --zenoh-config "$WORK/client.json5" > /dev/null 2>&1 &
        pong_pid=$!
        out=$(in_ns "$NS2" "$place" "$BIN/asesim" bench --rtt-connect "tcp/$H1A:7447" \
            --zenoh-config "$WORK/client.json5" --pings "$PINGS" 2>&1 || true)
    else
        in_ns "$NS3" "$place" "$BIN/asesim" bench --pong "tcp/$H2:7461" \
            --zenoh-config "$WORK/peer-h3.json5" > /dev/null 2>&1 &
        pong_pid=$!
        out=$(in_ns "$NS2" "$place" "$BIN/asesim" bench --rtt-connect "tcp/$H3:7461" \
            --zenoh-config "$WORK/peer-h2.json5" --pings "$PINGS" 2>&1 || true)
    fi
    kill "$pong_pid" 2>/dev/null || true
    wait "$pong_pid" 2>/dev/null || true
    local p50
    p50=$(echo "$out" | sed -n 's/.*p50 \([0-9.]*\) us.*/\1/p')
    if [ -z "$p50" ]; then
        echo "round trip ($layout, $place) failed: $out" >&2
        p50=nan
    fi
    echo "$p50"
}

# one_run LAYOUT PLACE N PATH GROUPS REC -> sets US (us/step; run in this shell, not a
# subshell, so that the cleanup knows every pid)
one_run() {
    local layout=$1 place=$2 n=$3 path=$4 groups=$5 rec=$6
    local run=scale-$layout-$n-$rec-$RANDOM
    local c1 c2 c3 l1 l2 l3
    if [ "$layout" = client ]; then
        c1=(--mode client --connect "tcp/$H1A:7447")
        c2=(--mode client --connect "tcp/$H1A:7447")
        c3=(--mode client --connect "tcp/$H1B:7447")
        l1=(--mode client --connect "tcp/$H1A:7447")
    else
        l1=(--listen "tcp/$H1A:7450" --listen "tcp/$H1B:7450")
        c1=(--connect "tcp/$H1A:7450" --listen "tcp/$H1A:0")
        c2=(--connect "tcp/$H1A:7450" --listen "tcp/$H2:0")
        c3=(--connect "tcp/$H1B:7450" --listen "tcp/$H3:0")
    fi
    local common=(--scenario "$path" --run-id "$run")
    local colo=() kids=()
    IFS=';' read -r -a gs <<< "$groups"
    for g in "${gs[@]}"; do colo+=(--colocate "$g"); done
    local norec=()
    [ "$rec" = off ] && norec=(--no-recorder)
    in_ns "$NS1" "$place" "$BIN/asesim-clock" "${common[@]}" "${l1[@]}" "${norec[@]}" "${colo[@]}" \
        > "$WORK/clock.out" 2> "$WORK/clock.err" &
    local clock=$!
    PIDS+=("$clock")
    sleep 0.3
    if [ "$rec" = on ]; then
        in_ns "$NS1" "$place" "$BIN/asesim-recorder" "${common[@]}" "${c1[@]}" --out "$WORK/$run.mcap" \
            > /dev/null 2> "$WORK/recorder.err" &
        kids+=($!)
    fi
    for i in $(seq 1 $((n / 2))); do
        in_ns "$NS2" "$place" "$BIN/asesim-oscillator" "${common[@]}" "${c2[@]}" --node "mass_b_$i" \
            > /dev/null 2>> "$WORK/nodes.err" &
        kids+=($!)
        in_ns "$NS3" "$place" "$BIN/asesim-node" "${common[@]}" "${c3[@]}" --node "mass_a_$i,coupling_$i" \
            > /dev/null 2>> "$WORK/nodes.err" &
        kids+=($!)
    done
    PIDS+=("${kids[@]}")
    local ok=0
    wait "$clock" || ok=$?
    for k in "${kids[@]}"; do wait "$k" 2>/dev/null || true; done
    rm -f "$WORK/$run.mcap"
    if [ $ok != 0 ]; then
        echo "run $run failed:" >&2
        cat "$WORK/clock.err" >&2
        tail -5 "$WORK/nodes.err" >&2 || true
        US=nan
        return
    fi
    US=$(sed -n 's/.*(\([0-9.]*\) us\/step.*/\1/p' "$WORK/clock.out" | head -1)
}

for layout in $LAYOUTS; do
    for place in $PLACES; do
        router=""
        if [ "$layout" = client ]; then
            in_ns "$NS1" "$place" "$BIN/asesim" router --listen "tcp/$H1A:7447" --listen "tcp/$H1B:7447" \
                > "$WORK/router.out" 2>&1 &
            router=$!
            PIDS+=("$router")
            sleep 1
        fi
        r=$(rtt "$layout" "$place")
        declare -A first=()
        while IFS=$'\t' read -r n path groups; do
            for rec in $RECORDERS; do
                one_run "$layout" "$place" "$n" "$path" "$groups" "$rec"
                us=$US
                [ -z "${first[$rec]:-}" ] && first[$rec]=$us
                x=$(python3 -c "print(f'{float(\"$us\") / float(\"${first[$rec]}\"):.2f}')" 2>/dev/null || echo nan)
                printf '%-7s %-5s %6s %4s %7s us %12s %9s\n' "$layout" "$place" "$n" "$rec" "$r" "$us" "$x" | tee -a "$RESULTS"
            done
        done < "$WORK/scales.tsv"
        unset first
        if [ -n "$router" ]; then
            kill "$router" 2>/dev/null || true
            wait "$router" 2>/dev/null || true
        fi
    done
done
echo "x first = step time / step time of the first N with the same layout, placement and recorder"
