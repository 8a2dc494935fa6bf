#!/usr/bin/env python3
"""The oscillator's `coupling` node written in Python: a drop-in replacement for
`asesim-oscillator --node coupling`, speaking only the documented protocol (envelope
layout in the msgs crate docs, node protocol in the zbus crate docs) through the
eclipse-zenoh Python package. Nothing of the Rust code is imported.

    python3 tests/py/coupling_node.py --scenario configs/scenarios/oscillator.toml \
        --node coupling --connect tcp/127.0.0.1:7447 --listen tcp/127.0.0.1:0

The force is the same IEEE 754 double arithmetic, in the same order, as
oscillator::Coupling::output: f_a = k*(x_b - x_a) + c*(v_b - v_a), f_b = -f_a
(Rust does not contract a*b+c into a fused multiply-add, and neither does CPython), so
the run is bit for bit the run with the Rust node.

Exit status: 0 when the coordinator ends a completed run; 1 on any failure (abort,
coordinator gone, bad message), after reporting it in a Failed heartbeat.
"""

import argparse
import json
import os
import queue
import sys
import threading
import time
import tomllib

import zenoh

import asesim_wire as w

HEARTBEAT_S = 0.1  # zbus::HEARTBEAT
HELLO_S = 0.05  # zbus HELLO_PERIOD
COORDINATOR = "_clock"


class NodeError(Exception):
    pass


def load_node(path, name):
    with open(path, "rb") as f:
        s = tomllib.load(f)
    for n in s.get("node", []):
        if n.get("name") == name:
            if n.get("module") != "coupling":
                raise NodeError(f"{path}: node '{name}' is a '{n.get('module')}', not a coupling")
            p = n.get("params", {})
            k = float(p["stiffness_n_m"])
            c = float(p.get("damping_n_s_m", 0.0))
            ins = n.get("inputs", {})
            src = {port: tuple(ins[port].split("/", 1)) for port in ("a", "b")}
            return s["run"]["name"], k, c, src
    raise NodeError(f"{path}: the scenario has no node '{name}'")


class Node:
    def __init__(self, args):
        run_name, self.k, self.c, self.src = load_node(args.scenario, args.node)
        self.run = args.run_id or run_name
        self.name = args.node
        self.events = queue.Queue()
        self.lock = threading.Lock()
        self.status = dict(phase=w.JOINING, step=0, stage=0, compute_ns=0, wait_ns=0, error=None)
        self.stop = threading.Event()
        if args.key_file:
            with open(args.key_file) as f:
                key_hex = f.read()
        elif w.KEY_ENV in os.environ:
            key_hex = os.environ[w.KEY_ENV]
        else:
            raise NodeError(f"no run key: --key-file FILE or {w.KEY_ENV} (64 hex digits)")
        self.seal = w.Seal(key_hex)
        self.put_lock = threading.Lock()

        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps(args.mode))
        if args.connect:
            conf.insert_json5("connect/endpoints", json.dumps(args.connect))
        if args.listen:
            conf.insert_json5("listen/endpoints", json.dumps(args.listen))
        conf.insert_json5("scouting/multicast/enabled", "false")
        self.session = zenoh.open(conf)
        self.keep = []
        # Subscribers first, then the liveliness token (whoever sees us can reach us).
        for provider in sorted({n for n, _ in self.src.values()}):
            self.keep.append(self.session.declare_subscriber(w.key(self.run, "node_data", provider), self.on_data))
        self.keep.append(self.session.declare_subscriber(w.key(self.run, "control"), self.on_control))
        self.keep.append(
            self.session.liveliness().declare_subscriber(w.key(self.run, "alive", COORDINATOR), lambda s: self.events.put(("alive", s.kind == zenoh.SampleKind.PUT)), history=True)
        )
        pub = dict(congestion_control=zenoh.CongestionControl.BLOCK, express=True)
        # One publisher per port and stage: the stage is the last chunk of a data key.
        self.out = {(p, g): self.session.declare_publisher(w.key(self.run, "data", self.name, p, g), **pub) for p in ("force_on_a", "force_on_b") for g in (1, 2, 3, 4)}
        self.hello = self.session.declare_publisher(w.key(self.run, "hello", self.name), **pub)
        self.status_pub = self.session.declare_publisher(w.key(self.run, "status", self.name), **pub)
        self.keep.append(self.session.liveliness().declare_token(w.key(self.run, "alive", self.name)))
        self.hb = threading.Thread(target=self.heartbeat, daemon=True)
        self.hb.start()

    def put(self, pub, envelope):
        """Seals and puts under one lock: a key's sequence numbers leave in order."""
        with self.put_lock:
            pub.put(self.seal.seal(str(pub.key_expr), envelope))

    def on_control(self, s):
        env = self.seal.open(str(s.key_expr), s.payload.to_bytes())
        if env is not None:
            self.events.put(("ctl", env))

    def on_data(self, s):
        k = str(s.key_expr)
        env = self.seal.open(k, s.payload.to_bytes())
        if env is None:
            return  # not of this run (a stranger, a replay): dropped, counted
        # asesim/{run}/data/{node}/{port}/{stage}, or .../{node}/_hello
        parts = k.split("/")
        if parts[-1] == "_hello":
            node, port = parts[-2:]
        else:
            node, port = parts[-3:-1]
        self.events.put(("data", node, port, env))

    def status_bytes(self):
        with self.lock:
            st = dict(self.status)
        return st["step"], w.status(self.name, st["phase"], st["step"], st["stage"], st["compute_ns"], st["wait_ns"], st["error"])

    def publish_status(self):
        step, p = self.status_bytes()
        self.put(self.status_pub, w.envelope(self.run, step, 0, w.STATUS, p))

    def heartbeat(self):
        while not self.stop.is_set():
            self.publish_status()
            time.sleep(HEARTBEAT_S)

    def set(self, **kw):
        with self.lock:
            self.status.update(kw)

    def serve(self):
        expected = {n for n, _ in self.src.values()}
        heard = set()
        port_of = {v: port for port, v in self.src.items()}  # (node, port) -> 'a' / 'b'
        started = finished = coordinator_seen = False
        last_step = None
        step, stage = 0, 1
        inputs = {}  # (step, stage) -> {'a': (x, v), 'b': (x, v)}
        compute = wait = 0
        next_hello = 0.0
        while True:
            now = time.monotonic()
            if not started:
                if now >= next_hello:
                    _, p = self.status_bytes()
                    self.put(self.hello, w.envelope(self.run, 0, 0, w.STATUS, p))
                    next_hello = now + HELLO_S
                if heard == expected and self.status["phase"] == w.JOINING:
                    self.set(phase=w.READY)
                    self.publish_status()
            t = time.monotonic_ns()
            try:
                ev = self.events.get(timeout=0.02)
            except queue.Empty:
                continue
            if started and not finished:
                wait += time.monotonic_ns() - t
            kind = ev[0]
            if kind == "data":
                _, node, port, b = ev
                if port == "_hello":
                    if node in expected:
                        heard.add(node)
                    continue
                which = port_of.get((node, port))
                if which is None:
                    continue
                try:
                    run_id, s_step, s_stage, variant, f = w.decode(b)
                except w.WireError as e:
                    raise NodeError(f"message on {node}/{port}: {e}") from e
                if run_id != self.run:
                    raise NodeError(f"message on {node}/{port}: message of run '{run_id}' on run '{self.run}'s key")
                if variant != w.MASS_STATE:
                    raise NodeError(f"input '{which}' got payload variant {variant} at step {s_step} stage {s_stage}, expected MassState")
                if (s_step, s_stage) < (step, stage):
                    raise NodeError(f"input '{which}' stamped step {s_step} stage {s_stage} arrived after that stage was done")
                slot = inputs.setdefault((s_step, s_stage), {})
                if which in slot:
                    raise NodeError(f"input '{which}' received twice for step {s_step} stage {s_stage}")
                slot[which] = (f["position_m"], f["velocity_m_s"])
            elif kind == "ctl":
                try:
                    run_id, _, _, variant, f = w.decode(ev[1])
                except w.WireError as e:
                    raise NodeError(f"coordinator command: {e}") from e
                if run_id != self.run or variant != w.CONTROL:
                    raise NodeError("coordinator command: not a Control message of this run")
                cmd = f["cmd"]
                if cmd == "Start":
                    if not started and heard == expected:
                        started = True
                        last_step = f["last_step"]
                        self.set(phase=w.RUNNING)
                        self.publish_status()
                elif cmd == "Abort":
                    raise NodeError(f"run aborted by the coordinator: {f['reason']}")
                elif cmd == "End":
                    if finished:
                        return
                    raise NodeError("the coordinator ended the run before this node finished")
                # Grant: a pure feedthrough node is paced by its inputs.
            elif kind == "alive":
                if ev[1]:
                    coordinator_seen = True
                elif coordinator_seen:
                    raise NodeError("the coordinator went away (its liveliness token was dropped)")
            # Evaluate every stage whose inputs are complete, in stamp order.
            t = time.monotonic_ns()
            while started and not finished and len(inputs.get((step, stage), {})) == 2:
                u = inputs.pop((step, stage))
                (xa, va), (xb, vb) = u["a"], u["b"]
                # oscillator::Coupling::output, operation for operation.
                f_on_a = self.k * (xb - xa) + self.c * (vb - va)
                self.put(self.out[("force_on_a", stage)], w.envelope(self.run, step, stage, w.FORCE_1D, w.force_1d(f_on_a)))
                self.put(self.out[("force_on_b", stage)], w.envelope(self.run, step, stage, w.FORCE_1D, w.force_1d(-f_on_a)))
                if step == last_step:
                    finished = True
                    self.set(phase=w.DONE, step=step, stage=stage)
                    self.publish_status()
                elif stage == 4:
                    step, stage = step + 1, 1
                else:
                    stage += 1
            compute += time.monotonic_ns() - t
            self.set(step=step, stage=stage, compute_ns=compute, wait_ns=wait)

    def close(self):
        self.stop.set()
        self.hb.join()
        self.session.close()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", required=True)
    ap.add_argument("--node", required=True)
    ap.add_argument("--run-id")
    ap.add_argument("--mode", default="peer", choices=["peer", "client"])
    ap.add_argument("--connect", action="append", default=[])
    ap.add_argument("--listen", action="append", default=[])
    ap.add_argument("--key-file", help="the run key (64 hex digits); default: $ASESIM_RUN_KEY")
    args = ap.parse_args()
    node = None
    try:
        node = Node(args)
        node.serve()
        node.close()
        return 0
    except (NodeError, OSError, KeyError, ValueError, zenoh.ZError) as e:
        print(f"asesim coupling[{args.node}] (python): error: {e}", file=sys.stderr)
        if node is not None:
            node.set(phase=w.FAILED, error=str(e))
            node.publish_status()
            time.sleep(0.1)
            node.close()
        return 1


if __name__ == "__main__":
    sys.exit(main())
