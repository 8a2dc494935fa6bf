#!/usr/bin/env python3
"""HELICS 3.6.1 benchmark of asesim's oscillator lockstep data flow.

    python3 tools/helics/helics_bench.py --scenario configs/scenarios/oscillator.toml \
        --steps N [--cpus LIST] [--staging offset|wait]

Starts a HELICS broker (the bundled `helics_broker`, core type tcp_ss, on a free port)
and three value federates, each a separate process: mass_a, mass_b (state owners,
states x and v) and coupling (feedthrough: f_a = k (x_b - x_a) + c (v_b - v_a),
f_b = -f_a). The physics (masses, anchor and coupling stiffness/damping, initial state,
dt) is read from the scenario TOML, as asesim reads it. With --cpus LIST every process
(broker and federates) is started under `taskset -c LIST`; by default none, i.e. left
to the scheduler.

The data flow is asesim's: classical RK4, four stages per step, and at each stage the
masses publish their stage state -> coupling computes and publishes the forces -> the
masses compute their stage derivatives. Every federate makes exactly one HELICS time
request per stage (four per step), and every stage is two one-way hops deep
(masses -> coupling -> masses), with no lag: coupling sees the masses' stage-s states
and the masses see the stage-s forces within stage s. How that is expressed in HELICS
time is explained at `stage_times` below.

Timing: the clock (CLOCK_MONOTONIC, common to all processes on the machine) starts when
the masses are granted the first stage time (all three federates have then entered
execution mode and made their first time request) and stops when the last mass is
granted the time at which the final stage's forces are visible to it. Start-up,
connection and entering execution mode are outside the window, as is disconnection.

The final x_a is checked against an in-script monolithic RK4 of the same 4-state
system (same dt, same number of steps) to 1e-9 relative; a mismatch (e.g. a staging
that lags by a stage) fails the run.

Prints one JSON line on stdout; diagnostics go to stderr. Exit status: 0 ok, 1 a
federate/broker failed or timed out or the trajectory is wrong, 2 usage/environment
(helics not installed: `pip install helics==3.6.1`).
"""

import argparse
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import tomllib

HELICS_PIN = "3.6.1"
INSTALL_HINT = f"pip install helics=={HELICS_PIN}"
REL_TOL = 1e-9

# RK4 stage fractions of the step at which stages 2..4 are evaluated (stage 1 at 0).
STAGE_C = (0.5, 0.5, 1.0)


def die(code, msg):
    print(f"helics_bench: {msg}", file=sys.stderr)
    sys.exit(code)


def now_ns():
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


# --------------------------------------------------------------------------- physics


def load_scenario(path):
    """The oscillator's parameters from the scenario TOML, with asesim's defaults
    (nodes/oscillator/src/lib.rs: anchor stiffness/damping, x0, v0 and coupling damping
    default to 0)."""
    with open(path, "rb") as f:
        doc = tomllib.load(f)
    dt = float(doc["run"]["dt_s"])
    nodes = doc.get("node", [])
    couplings = [n for n in nodes if n.get("module") == "coupling"]
    masses = {n["name"]: n for n in nodes if n.get("module") == "mass"}
    if len(couplings) != 1 or len(masses) != 2:
        raise ValueError(
            f"{path}: expected one 'coupling' node and two 'mass' nodes, "
            f"got {len(couplings)} and {len(masses)}"
        )
    cpl = couplings[0]
    cin = cpl.get("inputs", {})
    out = {"dt": dt, "coupling": cpl["name"], "t_end_s": doc["run"].get("t_end_s")}
    for side, port in (("a", "force_on_a"), ("b", "force_on_b")):
        src = cin.get(side, "")
        mname = src.split("/")[0]
        if src != f"{mname}/state" or mname not in masses:
            raise ValueError(f"{path}: coupling input '{side}' = '{src}' is not a mass's state")
        m = masses[mname]
        want = f"{cpl['name']}/{port}"
        if m.get("inputs", {}).get("force") != want:
            raise ValueError(f"{path}: {mname}'s force input is not '{want}'")
        p = m.get("params", {})
        out[side] = {
            "name": mname,
            "m": float(p["mass_kg"]),
            "k": float(p.get("anchor_stiffness_n_m", 0.0)),
            "c": float(p.get("anchor_damping_n_s_m", 0.0)),
            "x0": float(p.get("x0_m", 0.0)),
            "v0": float(p.get("v0_m_s", 0.0)),
            "state": f"{mname}/state",
            "force": want,
        }
    cp = cpl.get("params", {})
    out["K"] = float(cp["stiffness_n_m"])
    out["C"] = float(cp.get("damping_n_s_m", 0.0))
    return out


def coupling_force(K, C, xa, va, xb, vb):
    """Force on a (tension of the coupling pulls a toward b); the force on b is -this."""
    return K * (xb - xa) + C * (vb - va)


def mass_accel(m, F, x, v):
    return (F - m["k"] * x - m["c"] * v) / m["m"]


def reference_rk4(p, steps):
    """Monolithic classical RK4 of the 4-state chain, same operations as the federates."""
    a, b, dt, K, C = p["a"], p["b"], p["dt"], p["K"], p["C"]
    xa, va, xb, vb = a["x0"], a["v0"], b["x0"], b["v0"]
    for _ in range(steps):
        x0a, v0a, x0b, v0b = xa, va, xb, vb
        sa, sb = [], []  # stage derivatives (dx, dv)
        for s in range(4):
            fa = coupling_force(K, C, xa, va, xb, vb)
            ka = (va, mass_accel(a, fa, xa, va))
            kb = (vb, mass_accel(b, -fa, xb, vb))
            sa.append(ka)
            sb.append(kb)
            if s < 3:
                h = STAGE_C[s] * dt
                xa, va = x0a + h * ka[0], v0a + h * ka[1]
                xb, vb = x0b + h * kb[0], v0b + h * kb[1]
            else:
                xa, va = rk4_combine(dt, x0a, v0a, sa)
                xb, vb = rk4_combine(dt, x0b, v0b, sb)
    return xa, va, xb, vb


def rk4_combine(dt, x0, v0, k):
    f = dt / 6.0
    x = x0 + f * (k[0][0] + 2.0 * k[1][0] + 2.0 * k[2][0] + k[3][0])
    v = v0 + f * (k[0][1] + 2.0 * k[1][1] + 2.0 * k[2][1] + k[3][1])
    return x, v


# --------------------------------------------------------------------------- staging


def stage_times(dt, staging):
    """HELICS times, in integer ns, of the stage-k exchange (k = 0 .. 4N-1; stage s of
    step n is k = 4n + s): (mass_ns(k), coupling_ns(k)).

    The system is autonomous, so HELICS time here is only the exchange's clock: one
    stage = dt/4 of HELICS time (a step advances it by dt), and k starts at 1 quarter so
    that the first grant is a real time request (t = 0 is execution-mode entry).

    HELICS's rule is that a value published at time t is seen by a subscriber whose
    granted time is >= t *and* that was granted after the publisher moved on from t; two
    federates requesting the same t are normally granted t together and would then see
    each other's t-values only at their next grant (a lag of one stage). Both forms
    below avoid that, with one time request per federate per stage:

    * "offset" (default): the masses are granted t_k = (k+1) dt/4 and publish their
      stage-k state at t_k; the coupling requests t_k + dt/8 (half a stage later), which
      HELICS grants only when both masses have requested past it, i.e. after they have
      published at t_k, so it sees both stage-k states, and it publishes the stage-k
      forces at t_k + dt/8; the masses' next request, t_{k+1}, is granted only when the
      coupling has requested past it (t_{k+1} + dt/8), i.e. after it has published, so
      the masses see the stage-k forces, compute the stage-k derivatives and the
      stage-(k+1) state, and publish it at t_{k+1}. All three federates are
      uninterruptible, so a value arriving early (e.g. mass_a's state at t_k while the
      coupling waits for t_k + dt/8) cannot grant an intermediate time with only part
      of the inputs: every grant is exactly the requested time (checked).

    * "wait": masses and coupling at the same times t_k; the coupling has the flag
      wait_for_current_time_update, so HELICS grants it t_k only after every other
      federate has passed t_k (the masses have published at t_k and requested
      t_{k+1}); it publishes the forces at t_k, and the masses' grant of t_{k+1} (after
      the coupling requested t_{k+1}) delivers them. Masses uninterruptible as above.

    HELICS iterations (requestTimeIterative) would also give lag-free coupling but take
    at least two time-coordination rounds per stage; they are not used."""
    q2 = dt * 1e9 / 8.0  # half a stage, ns
    if abs(q2 - round(q2)) > 1e-6 or round(q2) < 1:
        raise ValueError(f"dt = {dt} s: dt/8 must be a whole number of ns for exact HELICS times")
    q = 2 * round(q2)  # a stage, ns
    off = q // 2 if staging == "offset" else 0

    def mass_ns(k):
        return (k + 1) * q

    def coupling_ns(k):
        return (k + 1) * q + off

    return mass_ns, coupling_ns


# --------------------------------------------------------------------------- federates


class Hot:
    """The few C-API calls of the stage loop, through pyhelics' cffi `lib` directly
    (pyhelics' wrappers allocate an error struct per call and helicsInputGetVector a
    1026-double buffer and a list), so that the Python share of the measurement stays
    small. Every call's error is checked."""

    def __init__(self, h):
        from helics.capi import ffi, lib

        self.h, self.lib, self.ffi = h, lib, ffi
        self.err = h.helicsErrorInitialize()
        self.vec = ffi.new("double[2]")
        self.size = ffi.new("int[1]")

    def check(self, what):
        e = self.err
        if e.error_code != 0:
            raise RuntimeError(f"{what}: [{e.error_code}] {self.ffi.string(e.message).decode()}")


def make_federate(h, name, a, wait_flag):
    fi = h.helicsCreateFederateInfo()
    h.helicsFederateInfoSetCoreTypeFromString(fi, a.core_type)
    h.helicsFederateInfoSetCoreInitString(fi, f"--federates=1 --timeout={a.connect_timeout}s")
    h.helicsFederateInfoSetBroker(fi, "127.0.0.1")
    h.helicsFederateInfoSetBrokerPort(fi, a.port)
    h.helicsFederateInfoSetFlagOption(fi, h.HELICS_FLAG_UNINTERRUPTIBLE, True)
    h.helicsFederateInfoSetFlagOption(fi, h.HELICS_FLAG_TERMINATE_ON_ERROR, True)
    if wait_flag:
        h.helicsFederateInfoSetFlagOption(fi, h.HELICS_FLAG_WAIT_FOR_CURRENT_TIME_UPDATE, True)
    h.helicsFederateInfoSetIntegerProperty(fi, h.HELICS_PROPERTY_INT_LOG_LEVEL, h.HELICS_LOG_LEVEL_WARNING)
    fed = h.helicsCreateValueFederate(name, fi)
    h.helicsFederateInfoFree(fi)
    return fed


def finish(h, fed):
    h.helicsFederateDisconnect(fed)
    h.helicsFederateFree(fed)
    h.helicsCloseLibrary()


def run_mass(a, p):
    import helics as h

    side = "a" if a.role == p["a"]["name"] else "b"
    m = p[side]
    dt, n_steps = p["dt"], a.steps
    mass_ns, _ = stage_times(dt, a.staging)
    fed = make_federate(h, m["name"], a, wait_flag=False)
    pub = h.helicsFederateRegisterGlobalPublication(fed, m["state"], h.HELICS_DATA_TYPE_VECTOR, "")
    sub = h.helicsFederateRegisterSubscription(fed, m["force"], "")
    h.helicsFederateEnterExecutingMode(fed)

    hot = Hot(h)
    lib, err, vec = hot.lib, hot.err, hot.vec
    fh, ph, sh = fed.handle, pub.handle, sub.handle
    request, publish, get, updated = (
        lib.helicsFederateRequestTime,
        lib.helicsPublicationPublishVector,
        lib.helicsInputGetDouble,
        lib.helicsInputIsUpdated,
    )

    x, v = m["x0"], m["v0"]
    wait_ns = 0
    # Synchronising request: granted when all three are executing and the coupling has
    # made its first request. The clock starts here; the stage-0 state is published.
    t_req = mass_ns(0) * 1e-9
    g = request(fh, t_req, err)
    hot.check("requestTime")
    t_start = now_ns()
    if abs(g - t_req) > 0.5e-9:
        raise RuntimeError(f"granted {g!r}, requested {t_req!r}")
    vec[0], vec[1] = x, v
    publish(ph, vec, 2, err)
    hot.check("publish")
    k = 0
    last = 4 * n_steps - 1
    for _ in range(n_steps):
        x0, v0 = x, v
        ks = []
        for s in range(4):
            # Stage-k forces: visible at the grant of the next mass time.
            t_req = mass_ns(k + 1) * 1e-9
            w0 = now_ns()
            g = request(fh, t_req, err)
            wait_ns += now_ns() - w0
            hot.check("requestTime")
            if abs(g - t_req) > 0.5e-9:
                raise RuntimeError(f"stage {k}: granted {g!r}, requested {t_req!r}")
            if not updated(sh):
                raise RuntimeError(f"stage {k}: no new force at t = {g!r}")
            F = get(sh, err)
            hot.check("getDouble")
            kk = (v, mass_accel(m, F, x, v))
            ks.append(kk)
            if s < 3:
                hs = STAGE_C[s] * dt
                x, v = x0 + hs * kk[0], v0 + hs * kk[1]
            else:
                x, v = rk4_combine(dt, x0, v0, ks)
            if k < last:
                vec[0], vec[1] = x, v
                publish(ph, vec, 2, err)
                hot.check("publish")
            k += 1
    t_end = now_ns()
    finish(h, fed)
    return {
        "role": a.role, "t_start_ns": t_start, "t_end_ns": t_end, "wait_ns": wait_ns,
        "requests": 4 * n_steps + 1, "x": x, "v": v, "version": h.helicsGetVersion(),
    }


def run_coupling(a, p):
    import helics as h

    dt, n_steps, K, C = p["dt"], a.steps, p["K"], p["C"]
    _, coupling_ns = stage_times(dt, a.staging)
    fed = make_federate(h, p["coupling"], a, wait_flag=(a.staging == "wait"))
    pa = h.helicsFederateRegisterGlobalPublication(fed, p["a"]["force"], h.HELICS_DATA_TYPE_DOUBLE, "N")
    pb = h.helicsFederateRegisterGlobalPublication(fed, p["b"]["force"], h.HELICS_DATA_TYPE_DOUBLE, "N")
    sa = h.helicsFederateRegisterSubscription(fed, p["a"]["state"], "")
    sb = h.helicsFederateRegisterSubscription(fed, p["b"]["state"], "")
    h.helicsFederateEnterExecutingMode(fed)

    hot = Hot(h)
    lib, err, vec, size = hot.lib, hot.err, hot.vec, hot.size
    fh, pah, pbh, sah, sbh = fed.handle, pa.handle, pb.handle, sa.handle, sb.handle
    request, publish, getv, updated = (
        lib.helicsFederateRequestTime,
        lib.helicsPublicationPublishDouble,
        lib.helicsInputGetVector,
        lib.helicsInputIsUpdated,
    )
    wait_ns = 0
    t_start = None
    for k in range(4 * n_steps):
        # Stage-k states of both masses: visible at this grant (see stage_times).
        t_req = coupling_ns(k) * 1e-9
        w0 = now_ns()
        g = request(fh, t_req, err)
        w1 = now_ns()
        if t_start is None:
            t_start = w1
        else:
            wait_ns += w1 - w0
        hot.check("requestTime")
        if abs(g - t_req) > 0.5e-9:
            raise RuntimeError(f"stage {k}: granted {g!r}, requested {t_req!r}")
        if not (updated(sah) and updated(sbh)):
            raise RuntimeError(f"stage {k}: a mass state was not updated at t = {g!r}")
        getv(sah, vec, 2, size, err)
        hot.check("getVector")
        xa, va = vec[0], vec[1]
        getv(sbh, vec, 2, size, err)
        hot.check("getVector")
        xb, vb = vec[0], vec[1]
        fa = coupling_force(K, C, xa, va, xb, vb)
        publish(pah, fa, err)
        hot.check("publish")
        publish(pbh, -fa, err)
        hot.check("publish")
    t_end = now_ns()
    finish(h, fed)
    return {
        "role": a.role, "t_start_ns": t_start, "t_end_ns": t_end, "wait_ns": wait_ns,
        "requests": 4 * n_steps, "version": h.helicsGetVersion(),
    }


def child_main(a):
    # Bound this process whatever happens inside HELICS's blocking calls: SIGALRM's
    # default action terminates it (no Python handler, which could not run while a C
    # call blocks).
    signal.signal(signal.SIGALRM, signal.SIG_DFL)
    signal.alarm(max(1, int(a.timeout) + 5))
    p = load_scenario(a.scenario)
    if a.role == p["coupling"]:
        r = run_coupling(a, p)
    elif a.role in (p["a"]["name"], p["b"]["name"]):
        r = run_mass(a, p)
    else:
        die(2, f"unknown role {a.role}")
    r["affinity"] = sorted(os.sched_getaffinity(0))
    with open(a.result + ".tmp", "w") as f:
        json.dump(r, f)
    os.replace(a.result + ".tmp", a.result)


# --------------------------------------------------------------------------- launcher


def free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def listening(port):
    """Whether some socket on this machine listens on TCP `port` (read from /proc, so
    without connecting to the broker)."""
    want = f":{port:04X}"
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            with open(table) as f:
                next(f)
                for line in f:
                    cols = line.split()
                    if cols[1].endswith(want) and cols[3] == "0A":
                        return True
        except (OSError, StopIteration):
            pass
    return False


def tail(path, n=15):
    try:
        with open(path, errors="replace") as f:
            lines = f.read().splitlines()
        return "\n".join("    " + l for l in lines[-n:]) or "    (empty)"
    except OSError:
        return "    (no log)"


class Procs:
    """Children, each in its own session (process group = its pid), all killed at the
    end by their own ids."""

    def __init__(self, cpus, logdir):
        self.cpus, self.logdir, self.items = cpus, logdir, []

    def spawn(self, name, argv):
        if self.cpus is not None:
            argv = ["taskset", "-c", self.cpus] + argv
        log = os.path.join(self.logdir, f"{name}.log")
        with open(log, "wb") as f:
            pr = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=f, stderr=subprocess.STDOUT,
                                  start_new_session=True)
        self.items.append((name, pr, log))
        return pr

    def kill_all(self):
        for _, pr, _ in self.items:
            if pr.poll() is None:
                try:
                    os.killpg(pr.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
        for _, pr, _ in self.items:
            try:
                pr.wait(timeout=5)
            except subprocess.TimeoutExpired:
                pass


def parent_main(a):
    try:
        import helics as h
        import helics.bin
    except ImportError as e:
        die(2, f"the HELICS Python package is not installed ({e}); install it with: {INSTALL_HINT}")
    version = h.helicsGetVersion()
    if not version.startswith(HELICS_PIN):
        print(f"helics_bench: warning: HELICS {version}, the benchmark is pinned to {HELICS_PIN} "
              f"({INSTALL_HINT})", file=sys.stderr)
    broker_bin = os.path.join(helics.bin.BIN_DIR, "helics_broker")
    if not os.access(broker_bin, os.X_OK):
        die(2, f"{broker_bin} not found or not executable (reinstall: {INSTALL_HINT})")
    if a.cpus is not None and shutil.which("taskset") is None:
        die(2, "--cpus needs taskset (util-linux)")
    if a.steps < 1:
        die(2, "--steps must be >= 1")
    try:
        p = load_scenario(a.scenario)
        stage_times(p["dt"], a.staging)
    except (OSError, KeyError, ValueError, tomllib.TOMLDecodeError) as e:
        die(2, f"scenario: {e}")
    if a.timeout is None:
        a.timeout = 60.0 + 0.02 * a.steps

    tmp = tempfile.mkdtemp(prefix="helics-bench-")
    procs = Procs(a.cpus, tmp)
    deadline = time.monotonic() + a.timeout

    def on_signal(signum, _frame):
        raise SystemExit(f"helics_bench: interrupted by signal {signum}")

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGHUP)}
    ok = False
    try:
        a.port = free_port()
        broker = procs.spawn("broker", [
            broker_bin, f"--coretype={a.core_type}", "--federates=3", "--name=asesim_bench_broker",
            "--local", f"--port={a.port}", "--loglevel=warning",
            f"--maxcosimduration={int(a.timeout) + 5}s",
        ])
        # Start the federates once the broker listens: a core that connects before that
        # retries only after ~2 s (not timed, but it slows every run down).
        while not listening(a.port) and broker.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
        me = os.path.abspath(__file__)
        roles = [p["a"]["name"], p["b"]["name"], p["coupling"]]
        feds = {}
        for role in roles:
            argv = [sys.executable, me, "--role", role, "--port", str(a.port),
                    "--scenario", a.scenario, "--steps", str(a.steps), "--staging", a.staging, "--core-type", a.core_type,
                    "--timeout", str(a.timeout), "--connect-timeout", str(a.connect_timeout),
                    "--result", os.path.join(tmp, f"{role}.json")]
            feds[role] = procs.spawn(role, argv)

        # Wait for the federates, failing fast if any of them (or the broker) dies.
        failed = None
        while failed is None:
            states = {r: pr.poll() for r, pr in feds.items()}
            bad = [r for r, c in states.items() if c not in (None, 0)]
            if bad:
                failed = f"federate {bad[0]} exited with status {states[bad[0]]}"
            elif all(c == 0 for c in states.values()):
                break
            elif broker.poll() is not None:
                # The broker ends when the federation does; before that is a failure.
                time.sleep(0.5)
                if None in (pr.poll() for pr in feds.values()):
                    failed = f"broker exited with status {broker.poll()} before the federates finished"
            elif time.monotonic() > deadline:
                failed = f"timed out after {a.timeout:.0f} s (raise --timeout?)"
            else:
                time.sleep(0.05)
        if failed:
            msg = [f"helics_bench: {failed}"]
            for name, _, log in procs.items:
                msg.append(f"  {name} log ({log}):\n{tail(log)}")
            print("\n".join(msg), file=sys.stderr)
            return 1
        try:
            broker.wait(timeout=5)
        except subprocess.TimeoutExpired:
            pass

        res = {}
        for role in roles:
            with open(os.path.join(tmp, f"{role}.json")) as f:
                res[role] = json.load(f)
        masses = [res[p["a"]["name"]], res[p["b"]["name"]]]
        t0 = min(r["t_start_ns"] for r in masses)
        t1 = max(r["t_end_ns"] for r in masses)
        wall = (t1 - t0) * 1e-9
        xa_ref, va_ref, xb_ref, vb_ref = reference_rk4(p, a.steps)
        xa = masses[0]["x"]
        rel = abs(xa - xa_ref) / max(abs(xa_ref), 1e-300)
        checks = [(xa, xa_ref), (masses[0]["v"], va_ref), (masses[1]["x"], xb_ref), (masses[1]["v"], vb_ref)]
        worst = max(abs(u - r) / max(abs(r), 1e-300) for u, r in checks)
        out = {
            "tool": "helics",
            "version": version.split()[0],
            "steps": a.steps,
            "wall_s": wall,
            "steps_per_s": a.steps / wall,
            "us_per_step": wall / a.steps * 1e6,
            "time_requests_per_step": 4,
            "cpus": a.cpus,
            # The CPUs the federates were allowed (set by --cpus, or inherited).
            "affinity": sorted(set().union(*(res[r]["affinity"] for r in roles))),
            "x_a_final": xa,
            "x_a_reference": xa_ref,
            "x_a_rel_error": rel,
            "staging": a.staging,
            "core_type": a.core_type,
            "processes": 4,
            "request_wait_share": {r: res[r]["wait_ns"] * 1e-9 / wall for r in roles},
        }
        print(json.dumps(out), flush=True)
        if not (worst <= REL_TOL):
            print(f"helics_bench: trajectory check FAILED: final state differs from the monolithic RK4 "
                  f"by {worst:.3e} relative (x_a {xa!r} vs {xa_ref!r}; tolerance {REL_TOL})", file=sys.stderr)
            return 1
        ok = True
        return 0
    finally:
        procs.kill_all()
        for s, h_ in old.items():
            signal.signal(s, h_)
        if ok and not a.keep_logs:
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            print(f"helics_bench: logs kept in {tmp}", file=sys.stderr)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="configs/scenarios/oscillator.toml")
    ap.add_argument("--steps", type=int, required=True, help="RK4 steps to time")
    ap.add_argument("--cpus", default=None,
                    help="run every process under `taskset -c CPUS` (e.g. 0); default: none")
    ap.add_argument("--staging", choices=("offset", "wait"), default="offset",
                    help="how a stage's two hops are ordered in HELICS time (see stage_times)")
    ap.add_argument("--timeout", type=float, default=None,
                    help="bound of the whole run, s (default 60 + 0.02 * steps)")
    ap.add_argument("--connect-timeout", type=float, default=30.0, help=argparse.SUPPRESS)
    ap.add_argument("--core-type", default="tcp_ss",
                    help="HELICS core type (default tcp_ss, the benchmark's; others for comparison)")
    ap.add_argument("--keep-logs", action="store_true", help="keep the processes' logs")
    ap.add_argument("--role", help=argparse.SUPPRESS)
    ap.add_argument("--port", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--result", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.role:
        child_main(a)
        return 0
    return parent_main(a)


if __name__ == "__main__":
    sys.exit(main())
