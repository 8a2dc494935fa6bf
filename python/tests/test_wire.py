"""The kit's codec against bytes the Rust side made: data/rust_envelopes.jsonl is what
msgs::encode gives for each envelope (written by tests/foreign_node.rs
`the_kits_wire_fixture_is_what_msgs_encodes`, which fails when msgs stops giving those
bytes), with the payload's fields as the recorder's JSON. Equality is exact: a codec
either gives the bytes or it does not."""

import json
import os
import struct

import pytest

from asesim_node import wire as w

FIXTURE = os.path.join(os.path.dirname(__file__), "data", "rust_envelopes.jsonl")


def lines():
    with open(FIXTURE) as f:
        return [json.loads(x) for x in f if x.strip()]


def control_fields(j):
    # serde's externally tagged enum: "End" or {"Start": {...}}.
    if isinstance(j, str):
        return {"cmd": j}
    (cmd, body), = j.items()
    return dict(cmd=cmd, **body)


def bits(v):
    """Floats by their bits (so -0.0 != 0.0), everything else as is."""
    if isinstance(v, float):
        return struct.pack("<d", v)
    if isinstance(v, list):
        return [bits(x) for x in v]
    if isinstance(v, dict):
        return {k: bits(x) for k, x in v.items()}
    return v


ENVELOPES = [x for x in lines() if x["name"] != "sealed"]


def test_the_fixture_covers_every_payload_type_the_kit_spells_out():
    spelled = {k for k, f in w.PAYLOADS if f is not None} | {"Control"}
    assert spelled <= {x["kind"] for x in ENVELOPES}


@pytest.mark.parametrize("x", ENVELOPES, ids=[x["name"] for x in ENVELOPES])
def test_encode_gives_the_rust_bytes(x):
    fields = control_fields(x["fields"]) if x["kind"] == "Control" else x["fields"]
    assert w.envelope(x["run_id"], x["step"], x["stage"], x["kind"], fields).hex() == x["hex"]


@pytest.mark.parametrize("x", ENVELOPES, ids=[x["name"] for x in ENVELOPES])
def test_decode_of_the_rust_bytes_gives_the_fields(x):
    run_id, step, stage, kind, fields = w.decode(bytes.fromhex(x["hex"]))
    want = control_fields(x["fields"]) if x["kind"] == "Control" else x["fields"]
    assert (run_id, step, stage, kind) == (x["run_id"], x["step"], x["stage"], x["kind"])
    assert bits(fields) == bits(want)


def test_the_documented_offsets():
    # msgs crate docs, "Envelope byte layout": version u16 at 0, run_id length u64 at 2,
    # run_id at 10, step u64 at 10+n, stage u8 at 18+n, variant u32 at 19+n, payload at 23+n.
    b = w.envelope("run-1", 42, 3, "MassState", {"position_m": 1.5, "velocity_m_s": -2.25})
    n = 5
    assert b[0:2] == (1).to_bytes(2, "little")
    assert b[2:10] == n.to_bytes(8, "little")
    assert b[10 : 10 + n] == b"run-1"
    assert b[10 + n : 18 + n] == (42).to_bytes(8, "little")
    assert b[18 + n] == 3
    assert b[19 + n : 23 + n] == (2).to_bytes(4, "little")  # MassState: index 2
    assert b[23 + n :] == struct.pack("<dd", 1.5, -2.25)


def test_a_foreign_version_is_named_with_both_versions():
    b = bytearray.fromhex(ENVELOPES[0]["hex"])
    b[0:2] = (7).to_bytes(2, "little")
    with pytest.raises(w.WireError, match="schema version 7, but this build speaks version 1"):
        w.decode(bytes(b))


def test_trailing_truncated_and_malformed_bytes_are_refused():
    b = bytes.fromhex(ENVELOPES[0]["hex"])
    with pytest.raises(w.WireError, match="trailing"):
        w.decode(b + b"\x00")
    with pytest.raises(w.WireError, match="truncated"):
        w.decode(b[:-1])
    with pytest.raises(w.WireError, match="too short"):
        w.decode(b[:1])
    status = next(x for x in ENVELOPES if x["name"] == "status_running")
    s = bytearray.fromhex(status["hex"])
    s[-1] = 2  # the Option tag of `error`
    with pytest.raises(w.WireError, match="error.*Option tag 2"):
        w.decode(bytes(s))
    # A length prefix larger than the message must not allocate.
    bad = bytearray(b)
    bad[2:10] = (1 << 62).to_bytes(8, "little")
    with pytest.raises(w.WireError, match="run_id: length"):
        w.decode(bytes(bad))


def test_a_payload_that_does_not_fit_its_type_is_named():
    with pytest.raises(w.WireError, match="lacks field.*velocity_m_s"):
        w.envelope("r", 0, 1, "MassState", {"position_m": 1.0})
    with pytest.raises(w.WireError, match="has no field.*speed"):
        w.envelope("r", 0, 1, "Force1D", {"force_n": 1.0, "speed": 2.0})
    with pytest.raises(w.WireError, match="body_from_ned.*3 elements.*4"):
        f = {n: 0.0 for n, _ in w.FIELDS["RigidBodyState"]}
        f.update(velocity_body_m_s=[0.0] * 3, position_ned_m=[0.0] * 3, body_from_ned=[1.0, 0.0, 0.0])
        w.envelope("r", 0, 1, "RigidBodyState", f)


def test_the_seal_is_the_rust_seal():
    x = next(x for x in lines() if x["name"] == "sealed")
    env = bytes.fromhex(x["envelope_hex"])
    s = w.Seal(x["key_hex"])
    s.sent[x["key_expr"]] = x["seq"] - 1
    assert s.seal(x["key_expr"], env).hex() == x["hex"]
    r = w.Seal(x["key_hex"])
    assert r.open(x["key_expr"], bytes.fromhex(x["hex"])) == env
    # A replay, another key expression, a flipped bit, another key: dropped, counted.
    assert r.open(x["key_expr"], bytes.fromhex(x["hex"])) is None
    assert w.Seal(x["key_hex"]).open(x["key_expr"].replace("/3", "/2"), bytes.fromhex(x["hex"])) is None
    flipped = bytearray.fromhex(x["hex"])
    flipped[30] ^= 1
    assert w.Seal(x["key_hex"]).open(x["key_expr"], bytes(flipped)) is None
    assert w.Seal("00" * 32).open(x["key_expr"], bytes.fromhex(x["hex"])) is None
    assert r.rejected == 1


def test_keys():
    assert w.data_key("r1", "mass_a", "state", 2) == "asesim/r1/data/mass_a/state/2"  # msgs::key doc example
    assert w.parse_data_key("asesim/r1/data/mass_a/state/2") == ("mass_a", "state", 2)
    assert w.parse_data_key("asesim/r1/data/mass_a/_hello") == ("mass_a", "_hello", 0)
    assert w.parse_data_key("asesim/r1/data/mass_a/state/5") is None
