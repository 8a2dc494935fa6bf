"""The kit's staged RK4 participant: the tableau, the stamped protocol (early inputs,
per-output feedthrough, the last step) and its errors."""

import math

import pytest

from asesim_node import Module, ModuleError, Participant, RunError, stage_time


class Decay(Module):
    """x' = lam x, no inputs; output the state."""

    inputs = {}
    outputs = {"state": ("MassState", [])}
    states = ["x"]
    lam = -1.0

    def initial_state(self):
        return [1.0]

    def output(self, port, ctx, x, u):
        return {"position_m": x[0], "velocity_m_s": 0.0}

    def derivatives(self, ctx, x, u):
        return [self.lam * x[0]]


def run_alone(p):
    """Advances a participant without inputs to its end; the states it published at
    each step boundary (stage 1)."""
    out, done = p.advance()
    assert done
    return [f["position_m"] for _, _, stage, _, f in out if stage == 1]


def test_one_step_is_the_rk4_stability_polynomial():
    # Classical RK4 on x' = lam x multiplies x by R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24,
    # z = lam h (Hairer, Norsett & Wanner, Solving ODEs I, sec. II.1; Butcher 2016,
    # sec. 23): equal to a few rounding errors of the polynomial's own evaluation.
    for lam, h in ((-1.0, 0.1), (-3.0, 0.25), (2.0, 0.01)):
        m = Decay(None)
        m.lam = lam
        x = run_alone(Participant("d", m, 0.0, h, 1))
        z = lam * h
        r = 1 + z + z * z / 2 + z**3 / 6 + z**4 / 24
        assert x == [1.0, pytest.approx(r, rel=4e-16, abs=0)]


class Oscillator(Module):
    """x'' = -x from x = 1, v = 0: x = cos t."""

    inputs = {}
    outputs = {"state": ("MassState", [])}
    states = ["position_m", "velocity_m_s"]

    def initial_state(self):
        return [1.0, 0.0]

    def output(self, port, ctx, x, u):
        return {"position_m": x[0], "velocity_m_s": x[1]}

    def derivatives(self, ctx, x, u):
        return [x[1], -x[0]]


def test_a_harmonic_oscillator_follows_cos_t_within_rk4s_phase_error():
    # RK4's phase error on x'' = -x is h^4/120 per unit time and its amplitude error
    # h^6/144 (from R(ih) above), so after t = 10 s with h = 0.01 |x - cos t| is below
    # 10 * 1e-8 / 120 = 8.3e-10 (plus rounding): 1e-9.
    h, n = 0.01, 1000
    xs = run_alone(Participant("o", Oscillator(None), 0.0, h, n))
    assert len(xs) == n + 1
    err = max(abs(x - math.cos(k * h)) for k, x in enumerate(xs))
    assert err < 1e-9
    assert err > 1e-11  # it is RK4's error, not an exact solution


def test_stage_times_are_integer_steps():
    # t = t0 + (k + frac) dt, never accumulated: step 3 stage 2 of dt 0.1 from t0 = 1.
    assert stage_time(1.0, 0.1, 3, 0.5) == 1.0 + 3.5 * 0.1


class Spring(Module):
    """A feedthrough node (output = -k * input) beside a non-feedthrough output."""

    inputs = {"a": "MassState", "b": "MassState"}
    outputs = {
        "constant": ("Force1D", []),
        "force": ("Force1D", ["a"]),
        "both": ("Force1D", ["a", "b"]),
    }
    states = []

    def output(self, port, ctx, x, u):
        if port == "constant":
            return {"force_n": 1.0}
        if port == "force":
            return {"force_n": -2.0 * u["a"]["position_m"]}
        return {"force_n": u["a"]["position_m"] + u["b"]["position_m"]}


def ms(x):
    return {"position_m": x, "velocity_m_s": 0.0}


def test_each_output_goes_when_its_own_feedthrough_inputs_have_come():
    p = Participant("s", Spring(None), 0.0, 0.1, 2)
    out, done = p.advance()
    assert [o[0] for o in out] == ["constant"] and not done
    p.deliver("a", 0, 1, "MassState", ms(3.0))
    out, _ = p.advance()
    assert [(o[0], o[4]) for o in out] == [("force", {"force_n": -6.0})]
    assert p.missing_inputs() == ["b"] and p.sent_outputs() == ["constant", "force"]
    p.deliver("b", 0, 1, "MassState", ms(4.0))
    out, _ = p.advance()
    # "both", then stage 2's "constant" at once (it needs nothing).
    assert [(o[0], o[1], o[2]) for o in out] == [("both", 0, 1), ("constant", 0, 2)]


def test_an_output_reading_an_input_it_does_not_declare_is_named():
    class Bad(Spring):
        outputs = {"force": ("Force1D", [])}

        def output(self, port, ctx, x, u):
            return {"force_n": u["a"]["position_m"]}

    with pytest.raises(RunError, match="output 'force' reads input 'a'.*feedthrough"):
        Participant("s", Bad(None), 0.0, 0.1, 2).advance()


def feed(p, order):
    outs = []
    for port, step, stage, x in order:
        p.deliver(port, step, stage, "MassState", ms(x))
        out, _ = p.advance()
        outs += out
    return outs


def test_early_inputs_wait_for_their_stage_and_give_the_same_result():
    stamps = [(k, s) for k in range(2) for s in (1, 2, 3, 4)] + [(2, 1)]
    in_order = [(port, k, s, 10 * k + s + (0.5 if port == "b" else 0.0)) for k, s in stamps for port in ("a", "b")]
    # Every b first, then every a: all of b arrives early.
    shuffled = [m for m in in_order if m[0] == "b"] + [m for m in in_order if m[0] == "a"]
    a = feed(Participant("s", Spring(None), 0.0, 0.1, 2), in_order)
    b = feed(Participant("s", Spring(None), 0.0, 0.1, 2), shuffled)
    key = lambda o: (o[1], o[2], o[0])  # noqa: E731
    assert sorted(a, key=key) == sorted(b, key=key)
    assert len(a) == 9 * 3  # 2 steps of 4 stages and the last step's stage 1, 3 ports each


def test_the_last_step_gives_outputs_only():
    p = Participant("d", Decay(None), 0.0, 0.5, 2)
    out, done = p.advance()
    assert done and [(o[1], o[2]) for o in out] == [(0, 1), (0, 2), (0, 3), (0, 4), (1, 1), (1, 2), (1, 3), (1, 4), (2, 1)]


def test_protocol_errors_are_named():
    p = Participant("s", Spring(None), 0.0, 0.1, 2)
    p.deliver("a", 0, 1, "MassState", ms(1.0))
    with pytest.raises(RunError, match="input 'a' received twice for step 0 stage 1"):
        p.deliver("a", 0, 1, "MassState", ms(1.0))
    with pytest.raises(RunError, match="input 'b' got Force1D at step 0 stage 1, expected MassState"):
        p.deliver("b", 0, 1, "Force1D", {"force_n": 0.0})
    with pytest.raises(RunError, match="stamped step 2 stage 2, outside the run"):
        p.deliver("b", 2, 2, "MassState", ms(1.0))
    with pytest.raises(RunError, match="no input port 'c'"):
        p.deliver("c", 0, 1, "MassState", ms(1.0))
    p.deliver("b", 0, 1, "MassState", ms(1.0))
    p.advance()
    with pytest.raises(RunError, match="arrived after that stage was done"):
        p.deliver("b", 0, 1, "MassState", ms(1.0))


def test_a_non_finite_state_is_named_with_its_step():
    class Blow(Decay):
        def derivatives(self, ctx, x, u):
            return [float("inf") if ctx.step == 2 else 0.0]

    with pytest.raises(RunError, match="state 'x' is inf at step 3"):
        Participant("d", Blow(None), 0.0, 0.1, 5).advance()


def test_a_module_error_names_the_step_and_stage():
    class Fails(Decay):
        def derivatives(self, ctx, x, u):
            if ctx.stage == 3:
                raise ModuleError("the table ends")
            return [0.0]

    with pytest.raises(RunError, match="node 'd' at step 0 stage 3: the table ends"):
        Participant("d", Fails(None), 0.0, 0.1, 5).advance()


def test_grants_hold_a_step_back():
    p = Participant("d", Decay(None), 0.0, 0.1, 5)
    p.grant(1)
    out, done = p.advance()
    assert not done and p.position() == (2, 1) and out[-1][1:3] == (1, 4)
    p.grant(9)
    _, done = p.advance()
    assert done


def test_end_step_changes_the_state_at_the_boundary():
    class Clamp(Decay):
        lam = 10.0

        def end_step(self, ctx, x, u):
            assert ctx.stage == 1
            x[0] = min(x[0], 2.0)

    xs = run_alone(Participant("d", Clamp(None), 0.0, 0.1, 3))
    assert xs[0] == 1.0 and xs[1:] == [2.0, 2.0, 2.0]
