"""The asesim wire format in plain Python: the envelope byte layout documented in
the `msgs` crate (schema version 1; bincode 1.3.3 fixed-width little-endian) and the
topic keys of `msgs::key`. Only the payloads a coupling node needs are spelled out
(Control, Status, MassState, Force1D); others decode to their raw bytes.

This module knows nothing of zenoh: it is the codec a node in another language has to
write, and nothing more.
"""

import hashlib
import hmac
import struct
import threading

SCHEMA_VERSION = 1

# Payload variant indices: the order of msgs::PayloadKind::ALL (the `payloads!` list).
CONTROL, STATUS, MASS_STATE, FORCE_1D = 0, 1, 2, 3

# msgs::NodePhase variant indices.
JOINING, READY, RUNNING, DONE, FAILED = range(5)

# msgs::Control variant indices.
START, GRANT, ABORT, END = range(4)


class WireError(Exception):
    """A message that is not a valid envelope of this schema version."""


# The run key (msgs `auth` docs): every message on the wire is the envelope, then a
# u64 sequence number (strictly increasing per key), then the first 16 bytes of
# HMAC-SHA256(key, key_expr || 0x00 || envelope || seq).
KEY_ENV = "ASESIM_RUN_KEY"
SEAL_LEN = 24


class Seal:
    """Seals what a node publishes and opens what it receives, with the run key (64
    hex digits). Thread-safe: zenoh callbacks and the node's threads share one."""

    def __init__(self, key_hex):
        key_hex = key_hex.strip()
        if len(key_hex) != 64:
            raise WireError(f"a run key is 64 hex digits, got {len(key_hex)} characters")
        self.key = bytes.fromhex(key_hex)
        self.lock = threading.Lock()
        self.sent = {}  # key expression -> last sequence number sent
        self.seen = {}  # key expression -> last sequence number accepted
        self.rejected = 0

    def _tag(self, key_expr, signed):
        return hmac.new(self.key, key_expr.encode("utf-8") + b"\x00" + signed, hashlib.sha256).digest()[:16]

    def seal(self, key_expr, envelope):
        """The wire bytes of `envelope` on `key_expr`. Call it where the message is put,
        under the same lock, so that sequence numbers leave in order."""
        with self.lock:
            seq = self.sent.get(key_expr, 0) + 1
            self.sent[key_expr] = seq
        signed = envelope + u64(seq)
        return signed + self._tag(key_expr, signed)

    def open(self, key_expr, msg):
        """The envelope of a sealed message, or None (counted) for a stranger's message
        or a replay: such a message is dropped, never a reason to stop."""
        if len(msg) >= SEAL_LEN:
            signed, tag = msg[:-16], msg[-16:]
            if hmac.compare_digest(self._tag(key_expr, signed), tag):
                seq = struct.unpack("<Q", signed[-8:])[0]
                with self.lock:
                    last = self.seen.get(key_expr)
                    if last is None or seq > last:
                        self.seen[key_expr] = seq
                        return signed[:-8]
        with self.lock:
            self.rejected += 1
        return None


class Reader:
    def __init__(self, b):
        self.b = b
        self.i = 0

    def take(self, n):
        if n < 0 or self.i + n > len(self.b):
            raise WireError(f"truncated message: needs {n} bytes at offset {self.i} of {len(self.b)}")
        v = self.b[self.i : self.i + n]
        self.i += n
        return v

    def u8(self):
        return self.take(1)[0]

    def u16(self):
        return struct.unpack("<H", self.take(2))[0]

    def u32(self):
        return struct.unpack("<I", self.take(4))[0]

    def u64(self):
        return struct.unpack("<Q", self.take(8))[0]

    def f64(self):
        return struct.unpack("<d", self.take(8))[0]

    def string(self):
        n = self.u64()
        try:
            return self.take(n).decode("utf-8")
        except UnicodeDecodeError as e:
            raise WireError(f"string is not UTF-8: {e}") from e

    def option_string(self):
        tag = self.u8()
        if tag == 0:
            return None
        if tag == 1:
            return self.string()
        raise WireError(f"invalid Option tag {tag}")


def u8(v):
    return struct.pack("<B", v)


def u32(v):
    return struct.pack("<I", v)


def u64(v):
    return struct.pack("<Q", v)


def f64(v):
    return struct.pack("<d", v)


def string(s):
    b = s.encode("utf-8")
    return u64(len(b)) + b


def option_string(s):
    return b"\x00" if s is None else b"\x01" + string(s)


def envelope(run_id, step, stage, variant, payload_bytes, version=SCHEMA_VERSION):
    """The bytes of an envelope (offsets as in the msgs crate docs)."""
    return struct.pack("<H", version) + string(run_id) + u64(step) + u8(stage) + u32(variant) + payload_bytes


def mass_state(position_m, velocity_m_s):
    return f64(position_m) + f64(velocity_m_s)


def force_1d(force_n):
    return f64(force_n)


def status(node, phase, step, stage, compute_ns, wait_ns, error):
    return string(node) + u32(phase) + u64(step) + u8(stage) + u64(compute_ns) + u64(wait_ns) + option_string(error)


def decode(b):
    """(run_id, step, stage, variant, fields) of an envelope. Raises WireError on a
    foreign version (naming both, as msgs::decode does), truncation or trailing bytes."""
    if len(b) < 2:
        raise WireError(f"message of {len(b)} bytes is too short for an envelope (it needs at least 2 for the version)")
    r = Reader(b)
    version = r.u16()
    if version != SCHEMA_VERSION:
        raise WireError(f"message has schema version {version}, but this build speaks version {SCHEMA_VERSION}")
    run_id = r.string()
    step = r.u64()
    stage = r.u8()
    variant = r.u32()
    if variant == MASS_STATE:
        fields = {"position_m": r.f64(), "velocity_m_s": r.f64()}
    elif variant == FORCE_1D:
        fields = {"force_n": r.f64()}
    elif variant == CONTROL:
        c = r.u32()
        if c == START:
            fields = {"cmd": "Start", "last_step": r.u64(), "granted_step": r.u64()}
        elif c == GRANT:
            fields = {"cmd": "Grant", "up_to_step": r.u64()}
        elif c == ABORT:
            fields = {"cmd": "Abort", "reason": r.string()}
        elif c == END:
            fields = {"cmd": "End"}
        else:
            raise WireError(f"unknown Control variant {c}")
    elif variant == STATUS:
        fields = {
            "node": r.string(),
            "phase": r.u32(),
            "step": r.u64(),
            "stage": r.u8(),
            "compute_ns": r.u64(),
            "wait_ns": r.u64(),
            "error": r.option_string(),
        }
    else:
        # Not needed by this node: keep the raw payload.
        fields = {"raw": r.take(len(b) - r.i)}
    if r.i != len(b):
        raise WireError(f"{len(b) - r.i} trailing bytes after the payload")
    return run_id, step, stage, variant, fields


def key(run, kind, node=None, port=None, stage=None):
    """msgs::key: the zenoh key of a topic of run `run`. A data key ends in the RK4
    stage (1..=4) of the message it carries."""
    return {
        "data": f"asesim/{run}/data/{node}/{port}/{stage}",
        "port_data": f"asesim/{run}/data/{node}/{port}/*",
        "hello": f"asesim/{run}/data/{node}/_hello",
        "node_data": f"asesim/{run}/data/{node}/**",
        "control": f"asesim/{run}/ctl",
        "status": f"asesim/{run}/status/{node}",
        "alive": f"asesim/{run}/alive/{node}",
    }[kind]
