#!/usr/bin/env python3
"""End-to-end check with an independent reader: runs the oscillator through
./launch.sh (the real binaries, one process per node), then reads the MCAP back
with the Python `mcap` package and checks every channel, its schema, the message
count (one per step per channel) and the final state against the exact solution
(matrix exponential of the chain's 4x4 system, computed here independently of the
Rust code)."""

import hashlib
import json
import math
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

from mcap.reader import make_reader

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "configs/scenarios/oscillator.toml"

passed = 0
failed = 0


def check(name, cond, detail=""):
    global passed, failed
    if cond:
        passed += 1
        print(f"ok    {name}")
    else:
        failed += 1
        print(f"FAIL  {name}: {detail}")


def matmul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(4)) for j in range(4)] for i in range(4)]


def expm(a):
    """exp(a) by scaling and squaring with a 30-term Taylor series (4x4)."""
    norm = max(sum(abs(x) for x in row) for row in a)
    s = max(0, int(math.ceil(math.log2(norm))) + 1) if norm > 0 else 0
    a = [[x / 2**s for x in row] for row in a]
    result = [[float(i == j) for j in range(4)] for i in range(4)]
    term = [row[:] for row in result]
    for k in range(1, 30):
        term = [[x / k for x in row] for row in matmul(term, a)]
        result = [[result[i][j] + term[i][j] for j in range(4)] for i in range(4)]
    for _ in range(s):
        result = matmul(result, result)
    return result


def exact_state(sc, t):
    p = {n["name"]: n.get("params", {}) for n in sc["node"]}
    a, b, c = p["mass_a"], p["mass_b"], p["coupling"]
    ma, mb = a["mass_kg"], b["mass_kg"]
    k, d = c["stiffness_n_m"], c.get("damping_n_s_m", 0.0)
    ka, ca = a.get("anchor_stiffness_n_m", 0.0), a.get("anchor_damping_n_s_m", 0.0)
    kb, cb = b.get("anchor_stiffness_n_m", 0.0), b.get("anchor_damping_n_s_m", 0.0)
    sysm = [
        [0, 1, 0, 0],
        [-(ka + k) / ma, -(ca + d) / ma, k / ma, d / ma],
        [0, 0, 0, 1],
        [k / mb, d / mb, -(kb + k) / mb, -(cb + d) / mb],
    ]
    e = expm([[x * t for x in row] for row in sysm])
    x0 = [a.get("x0_m", 0.0), a.get("v0_m_s", 0.0), b.get("x0_m", 0.0), b.get("v0_m_s", 0.0)]
    return [sum(e[i][j] * x0[j] for j in range(4)) for i in range(4)]


def main():
    sc = tomllib.loads(SCENARIO.read_text())
    steps = round((sc["run"]["t_end_s"] - sc["run"].get("t0_s", 0.0)) / sc["run"]["dt_s"])
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "e2e.mcap"
        try:
            r = subprocess.run(
                [str(ROOT / "launch.sh"), str(SCENARIO), "--out", str(out)],
                capture_output=True, text=True, timeout=600,
            )
        except subprocess.TimeoutExpired:
            check("launch.sh finishes within 600 s", False, "timed out")
            return
        check("launch.sh exits 0", r.returncode == 0, r.stdout + r.stderr)
        check("launch.sh prints the summary", "real time" in r.stdout and "waiting" in r.stdout, r.stdout)
        if not out.exists():
            check("recording exists", False, str(out))
            return
        with open(out, "rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            check("recording has a summary (finalized)", summary is not None)
            schemas, channels, msgs = {}, {}, {}
            for schema, channel, message in reader.iter_messages():
                schemas[schema.name] = schema
                channels[channel.topic] = (schema, channel)
                msgs.setdefault(channel.topic, []).append(message)
            md = {m.name: m.metadata for m in reader.iter_metadata()}
            attached = {a.name: a.data for a in reader.iter_attachments()}
        expected = {f"/{n['name']}/{p}" for n in sc["node"] for p in
                    (["state"] if n["module"] == "mass" else ["force_on_a", "force_on_b"])}
        # Every recording carries the Foxglove log by default (no aircraft here: no
        # frames or scene); the rest is one channel per output.
        fox = {t for t, (s, _) in channels.items() if s.name.startswith("foxglove.")}
        check("the Foxglove log, by default", fox == {"/foxglove/log"}, str(sorted(fox)))
        check("one channel per output topic", set(channels) - fox == expected, f"{sorted(channels)} vs {sorted(expected)}")
        for topic, (schema, channel) in sorted(channels.items()):
            if topic in fox:
                continue
            check(f"{topic}: jsonschema schema {schema.name}", schema.encoding == "jsonschema" and schema.name.startswith("asesim."))
            check(f"{topic}: json messages", channel.message_encoding == "json")
            js = json.loads(schema.data)
            # (patternProperties: the fields msgs keeps out of the viewers' parser.)
            props = set(js.get("properties", {})) | {p.strip("^$") for p in js.get("patternProperties", {})}
            bad = [m for m in msgs[topic] if set(json.loads(m.data)) != props]
            check(f"{topic}: every message has exactly the schema's fields", not bad and props, f"{len(bad)} bad")
            check(f"{topic}: {steps + 1} messages (one per step)", len(msgs[topic]) == steps + 1, str(len(msgs[topic])))
            times = [m.log_time for m in msgs[topic]]
            check(f"{topic}: log_time is simulation time in ns",
                  times == [round(k * sc["run"]["dt_s"] * 1e9) for k in range(steps + 1)])
        check("metadata: scenario and versions", "asesim" in md and {"scenario", "asesim_version", "git_revision"} <= set(md["asesim"]))
        # The files the run read, attached, their SHA-256 (hashlib's) as listed: the
        # oscillator reads its scenario only.
        listed = md.get("asesim.files", {})
        check("attachments: the scenario file, byte for byte",
              attached == {SCENARIO.name: SCENARIO.read_bytes()}, str(sorted(attached)))
        check("metadata: asesim.files lists each attachment's SHA-256",
              listed == {n: hashlib.sha256(b).hexdigest() for n, b in attached.items()}, str(listed))
        check("metadata: asesim.rerun names the attached scenario",
              md.get("asesim.rerun", {}).get("scenario") == SCENARIO.name, str(md.get("asesim.rerun")))
        check("metadata: run complete", md.get("asesim.end", {}).get("status") == "complete", str(md.get("asesim.end")))
        t_end = sc["run"]["t_end_s"]
        x = exact_state(sc, t_end)
        a = json.loads(msgs["/mass_a/state"][-1].data)
        b = json.loads(msgs["/mass_b/state"][-1].data)
        got = [a["position_m"], a["velocity_m_s"], b["position_m"], b["velocity_m_s"]]
        err = max(abs(g - e) for g, e in zip(got, x))
        # Twice RK4's leading phase error (omega dt)^4 omega t / 120 = 1.2e-7 for the
        # faster mode (2.345 rad/s) at dt = 0.01 s, t = 20 s.
        check(f"final state matches the matrix exponential (max error {err:.2e} < 2.4e-7)", err < 2.4e-7, f"{got} vs {x}")


if __name__ == "__main__":
    try:
        main()
    except Exception as e:  # a crash is a failure, reported like the others
        check("e2e script runs", False, repr(e))
    print(f"e2e: {passed} passed, {failed} failed")
    sys.exit(1 if failed else 0)
