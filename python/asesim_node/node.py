"""A module on the bus: the node protocol of the zbus crate docs over eclipse-zenoh.

Subscribers (each input port at each stage, each sender's hello, the coordinator's
commands, heartbeat and liveliness) first, then the liveliness token, then a heartbeat
thread (Status every 100 ms, each followed by a WaitState), hellos every 50 ms until
the run starts; Ready once every sender's hello has come; Running on the first Start;
the staged RK4 participant in the main thread, fed by the callbacks through a queue.
"""

import json
import os
import queue
import threading
import time

import zenoh

from . import wire as w
from .participant import Participant, RunError
from .scenario import NodeConfig, ScenarioError

HEARTBEAT_S = 0.1  # zbus::HEARTBEAT
HELLO_S = 0.05  # zbus HELLO_PERIOD
DEFAULT_HANG_TIMEOUT_S = 1.5  # zbus watch::DEFAULT_HANG_TIMEOUT


class NodeError(Exception):
    """Why the node stops: names the node, and the port, step and stage where known."""


def read_key(key_file):
    """The run key: from `key_file`, else $ASESIM_RUN_KEY."""
    if key_file:
        try:
            with open(key_file) as f:
                return w.Seal(f.read())
        except OSError as e:
            raise NodeError(f"--key-file {key_file}: {e}") from e
        except w.WireError as e:
            raise NodeError(f"--key-file {key_file}: {e}") from e
    if w.KEY_ENV in os.environ:
        try:
            return w.Seal(os.environ[w.KEY_ENV])
        except w.WireError as e:
            raise NodeError(f"${w.KEY_ENV}: {e}") from e
    raise NodeError(f"no run key: --key-file FILE or {w.KEY_ENV} (64 hex digits; `asesim keygen`)")


def zenoh_config(mode="peer", connect=(), listen=(), config_file=None):
    """A zenoh configuration as the Rust processes build theirs: the file's, with
    mode, endpoints and (no) multicast scouting over it."""
    conf = zenoh.Config.from_file(config_file) if config_file else zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


class Node:
    """Runs one module as node `name` of the scenario `config` (a NodeConfig)."""

    def __init__(self, module_cls, config, seal, zconf, run_id=None):
        self.cfg = config
        config.check(module_cls)
        self.module = module_cls(config)
        self.run = run_id or config.run_name
        self.name = config.name
        self.seal = seal
        self.events = queue.Queue()
        self.lock = threading.Lock()
        self.put_lock = threading.Lock()
        self.stop = threading.Event()
        self.status = dict(phase="Joining", step=0, stage=0, compute_ns=0, wait_ns=0, error=None)
        self.computing_since = 0
        self.idle_since = 0
        self.busy_at = 0.0
        self.part = None
        # The participant and what feeds it, shared by the zenoh callbacks and the
        # main thread (Start, Grant): one lock.
        self.core = threading.Lock()
        self.pending = []
        self.failure = None
        self.finished = False
        self.coord_last = 0.0
        self.coord_timeout = DEFAULT_HANG_TIMEOUT_S
        # A dry check of the module before anything is on the wire: its declarations
        # and initial state (errors here stop the node before the run starts).
        Participant(self.name, self.module, config.t0_s, config.dt_s, 1)

        self.session = zenoh.open(zconf)
        self.keep = []
        self.senders = sorted({src for src, _ in config.inputs.values()})
        # (sender, its port) -> the input ports it feeds (one output may feed several).
        self.route = {}
        for port, src_port in config.inputs.items():
            self.route.setdefault(src_port, []).append(port)
        self.missing = [f"{a}/{b}" for a, b in config.inputs.values()]
        self.sent = []
        # Subscribers first, then the liveliness token (whoever sees us can reach us).
        for (src, sport) in sorted(self.route):
            for stage in (1, 2, 3, 4):
                self.keep.append(self.session.declare_subscriber(w.data_key(self.run, src, sport, stage), self._on_data))
        for src in self.senders:
            self.keep.append(self.session.declare_subscriber(w.hello_key(self.run, src), self._on_data))
        self.keep.append(self.session.declare_subscriber(w.control_key(self.run), self._on_control))
        self.keep.append(self.session.declare_subscriber(w.status_key(self.run, w.COORDINATOR), self._on_coordinator))
        self.keep.append(
            self.session.liveliness().declare_subscriber(
                w.alive_key(self.run, w.COORDINATOR), lambda s: self.events.put(("alive", s.kind == zenoh.SampleKind.PUT)), history=True
            )
        )
        pub = dict(congestion_control=zenoh.CongestionControl.BLOCK)
        self.out = {}
        for port in module_cls.outputs:
            for stage in (1, 2, 3, 4):
                self.out[(port, stage)] = self.session.declare_publisher(w.data_key(self.run, self.name, port, stage), **pub)
        self.hello = self.session.declare_publisher(w.hello_key(self.run, self.name), **pub)
        self.status_pub = self.session.declare_publisher(w.status_key(self.run, self.name), **pub)
        self.keep.append(self.session.liveliness().declare_token(w.alive_key(self.run, self.name)))
        self.hb = threading.Thread(target=self._heartbeat, daemon=True)
        self.hb.start()

    # ------------------------------------------------------------ callbacks

    def _on_data(self, s):
        """The hop path, as the Rust nodes do it: the input is decoded, handed to the
        participant, the participant advanced and its outputs published inside the
        zenoh callback, so no second thread wakes between a delivery and the next
        publication. Hellos and failures go to the main thread."""
        k = str(s.key_expr)
        env = self.seal.open(k, s.payload.to_bytes())
        if env is None:
            return  # not of this run (a stranger, a replay): dropped, counted
        where = w.parse_data_key(k)
        if where is None:
            return
        src, sport, _ = where
        if sport == "_hello":
            self.events.put(("hello", src))
            return
        with self.core:
            if self.failure is not None:
                return
            if self.part is None:
                self.pending.append((src, sport, env))  # a sender started first
                return
            try:
                self._deliver(src, sport, env)
                self._advance()
            except (NodeError, RunError) as e:
                self.failure = str(e)
                self.events.put(("failed", str(e)))
            except Exception as e:  # noqa: BLE001 - a zenoh callback must not swallow it
                self.failure = f"node '{self.name}': {type(e).__name__}: {e}"
                self.events.put(("failed", self.failure))

    def _on_control(self, s):
        env = self.seal.open(str(s.key_expr), s.payload.to_bytes())
        if env is not None:
            self.events.put(("ctl", env))

    def _on_coordinator(self, s):
        env = self.seal.open(str(s.key_expr), s.payload.to_bytes())
        if env is None:
            return
        try:
            run_id, _, _, kind, f = w.decode(env)
        except w.WireError:
            return
        if run_id != self.run:
            return
        with self.lock:
            if kind == "Status":
                self.coord_last = time.monotonic()
            elif kind == "WaitState" and f["hang_timeout_ns"] > 0:
                # At least 0.5 s: a shorter silence is scheduling noise (as zbus).
                self.coord_timeout = max(f["hang_timeout_ns"] * 1e-9, 0.5)
                self.coord_last = time.monotonic()

    # ------------------------------------------------------------ publishing

    def _put(self, pub, env):
        """Seals and puts under one lock: a key's sequence numbers leave in order."""
        with self.put_lock:
            pub.put(self.seal.seal(str(pub.key_expr), env))

    def _status_fields(self):
        with self.lock:
            st = dict(self.status)
        return dict(node=self.name, **st)

    def publish_status(self):
        st = self._status_fields()
        self._put(self.status_pub, w.envelope(self.run, st["step"], 0, "Status", st))

    def _wait_state(self):
        with self.lock:
            st = dict(self.status)
            since = self.computing_since
            missing, sent = self.missing, self.sent
        return dict(
            node=self.name,
            step=st["step"],
            stage=st["stage"],
            computing_ns=(time.monotonic_ns() - since) if since else 0,
            missing=missing,
            sent=sent,
            hang_timeout_ns=0,
        )

    def _heartbeat(self):
        while not self.stop.is_set():
            try:
                self.publish_status()
                ws = self._wait_state()
                self._put(self.status_pub, w.envelope(self.run, ws["step"], 0, "WaitState", ws))
            except zenoh.ZError:
                pass  # the session is closing
            time.sleep(HEARTBEAT_S)

    def set(self, **kw):
        with self.lock:
            self.status.update(kw)

    # ------------------------------------------------------------ the run

    def _fail(self, msg):
        raise NodeError(f"node '{self.name}': {msg}")

    def _deliver(self, src, sport, env):
        ports = self.route.get((src, sport))
        if not ports:
            return
        try:
            run_id, step, stage, kind, f = w.decode(env)
        except w.WireError as e:
            self._fail(f"message on {src}/{sport}: {e}")
        if run_id != self.run:
            self._fail(f"message on {src}/{sport}: message of run '{run_id}' on run '{self.run}'s key")
        for port in ports:
            self.part.deliver(port, step, stage, kind, f)

    def _advance(self):
        """Advances the participant as far as its inputs allow and publishes what it
        gives (under self.core)."""
        if self.finished:
            return
        t = time.monotonic_ns()
        with self.lock:
            if self.idle_since:
                self.status["wait_ns"] += t - self.idle_since
            self.computing_since = t
        out, finished = self.part.advance()
        for port, step, stage, kind, fields in out:
            try:
                env = w.envelope(self.run, step, stage, kind, fields)
            except w.WireError as e:
                self._fail(f"output '{port}' at step {step} stage {stage}: {e}")
            self._put(self.out[(port, stage)], env)
        step, stage = self.part.position()
        end = time.monotonic_ns()
        with self.lock:
            self.computing_since = 0
            self.idle_since = end
            self.missing = [f"{self.cfg.inputs[p][0]}/{self.cfg.inputs[p][1]}" for p in self.part.missing_inputs()]
            self.sent = self.part.sent_outputs()
            self.status["compute_ns"] += end - t
            self.status["step"], self.status["stage"] = step, stage
            if finished:
                self.status["phase"] = "Done"
        if finished:
            self.finished = True
            self.publish_status()

    def _start(self, f):
        """The first Start once Ready: the participant over the run's steps, fed what
        came before it."""
        with self.core:
            self.part = Participant(self.name, self.module, self.cfg.t0_s, self.cfg.dt_s, f["last_step"])
            self.part.grant(f["granted_step"])
            self.set(phase="Running")
            self.publish_status()
            with self.lock:
                self.idle_since = time.monotonic_ns()
            for p in self.pending:
                self._deliver(*p)
            self.pending.clear()
            self._advance()

    def _grant(self, up_to_step):
        with self.core:
            if self.part is not None:
                self.part.grant(up_to_step)
                self._advance()

    def serve(self):
        """Runs the node until the coordinator ends the run (returns) or it fails
        (raises NodeError or RunError)."""
        heard = set()
        started = coordinator_seen = False
        next_hello = 0.0
        while True:
            now = time.monotonic()
            if not started:
                if now >= next_hello:
                    st = self._status_fields()
                    self._put(self.hello, w.envelope(self.run, 0, 0, "Status", st))
                    next_hello = now + HELLO_S
                if heard >= set(self.senders) and self.status["phase"] == "Joining":
                    self.set(phase="Ready")
                    self.publish_status()
            with self.lock:
                last, timeout, busy = self.coord_last, self.coord_timeout, self.computing_since
            if busy:
                self.busy_at = now
            since = max(last, self.busy_at)
            if last and now - since > timeout:
                self._fail(f"the coordinator went silent: no heartbeat for {now - last:.1f} s (hang timeout {timeout:.1f} s): it is stopped, hung or cut off")
            try:
                ev = self.events.get(timeout=0.02)
            except queue.Empty:
                continue
            kind = ev[0]
            if kind == "hello":
                heard.add(ev[1])
            elif kind == "failed":
                raise NodeError(ev[1])
            elif kind == "ctl":
                try:
                    run_id, _, _, k, f = w.decode(ev[1])
                except w.WireError as e:
                    self._fail(f"coordinator command: {e}")
                if run_id != self.run or k != "Control":
                    self._fail("coordinator command: not a Control message of this run")
                cmd = f["cmd"]
                if cmd == "Start":
                    if not started and self.status["phase"] == "Ready":
                        started = True
                        self._start(f)
                elif cmd == "Grant":
                    self._grant(f["up_to_step"])
                elif cmd == "Abort":
                    self._fail(f"run aborted by the coordinator: {f['reason']}")
                elif cmd == "End":
                    with self.core:
                        finished = self.finished
                    if finished or self.cfg.may_end_early:
                        return
                    self._fail("the coordinator ended the run before this node finished")
            elif kind == "alive":
                if ev[1]:
                    coordinator_seen = True
                elif coordinator_seen:
                    self._fail("the coordinator went away (its liveliness token was dropped)")

    def fail(self, msg):
        """Reports a failure in a Failed heartbeat, gives it a moment to leave."""
        self.set(phase="Failed", error=msg)
        try:
            self.publish_status()
        except zenoh.ZError:
            pass
        time.sleep(0.1)

    def close(self):
        self.stop.set()
        self.hb.join()
        self.session.close()


def run(module_cls, scenario, node, run_id=None, mode="peer", connect=(), listen=(), zenoh_config_file=None, key_file=None):
    """Runs `module_cls` as node `node` of `scenario` until the run ends. Returns 0
    when the coordinator ends a completed run, 1 after a failure (reported on stderr
    and in a Failed heartbeat)."""
    import sys

    n = None
    try:
        cfg = NodeConfig(scenario, node)
        seal = read_key(key_file)
        n = Node(module_cls, cfg, seal, zenoh_config(mode, connect, listen, zenoh_config_file), run_id)
        n.serve()
        n.close()
        return 0
    except (NodeError, RunError, ScenarioError, OSError, zenoh.ZError) as e:
        print(f"asesim {module_cls.__name__}[{node}] (python): error: {e}", file=sys.stderr)
        if n is not None:
            n.fail(str(e))
            n.close()
        return 1
