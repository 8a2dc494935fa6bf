"""The fcs block arithmetic of asesim_node.blocks and the F-16 roll law built on it
(examples/f16_roll.py) against their defining equations."""

import cmath
import struct

import pytest

from asesim_node import NodeConfig, Participant
from asesim_node.blocks import Integrator, Lti, clamp, fsum, interp1, lag, second_order, signed_sum


def tf(num, den, s):
    p = lambda c: sum(ci * s ** (len(c) - 1 - i) for i, ci in enumerate(c))  # noqa: E731
    return p(num) / p(den)


def ss(block, s):
    """C (sI - A)^-1 B + D by Gaussian elimination in complex arithmetic."""
    n = block.n
    m = [[(s if i == j else 0) - block.A[i][j] for j in range(n)] + [block.B[i]] for i in range(n)]
    for c in range(n):
        piv = max(range(c, n), key=lambda r: abs(m[r][c]))
        m[c], m[piv] = m[piv], m[c]
        for r in range(n):
            if r != c:
                f = m[r][c] / m[c][c]
                m[r] = [a - f * b for a, b in zip(m[r], m[c])]
    x = [m[i][n] / m[i][i] for i in range(n)]
    return sum(cj * xj for cj, xj in zip(block.C, x)) + block.D


@pytest.mark.parametrize(
    "num,den",
    [
        ([1.0], [0.1, 1.0]),  # R3 prefilter 10/(s+10)
        ([4.0, 64.0, 6400.0], [1.0, 80.0, 6400.0]),  # R5 F_p
        ([2704.0], [1.0, 72.8, 2704.0]),  # R11' 52 rad/s, zeta 0.7
        ([2.0, 0.0], [0.5, 1.0]),  # a washout
    ],
)
def test_the_realization_has_the_transfer_function(num, den):
    # Controllable canonical form (Ogata, Modern Control Engineering, 5th ed., 9-2):
    # C (sI - A)^-1 B + D = num(s)/den(s) at every s; 1e-12 relative is a few roundings
    # of these 2x2 solves.
    b = Lti(num, den)
    for w in (0.3, 2.0 * cmath.pi * 3.34, 200.0):
        s = 1j * w
        assert abs(ss(b, s) - tf(num, den, s)) <= 1e-12 * abs(tf(num, den, s))


def test_second_order_is_wn2_over_its_polynomial():
    b = second_order(52.0, 0.7)
    assert (b.A, b.B, b.C, b.D) == ([[0.0, 1.0], [-2704.0, -72.8]], [0.0, 1.0], [2704.0, 0.0], 0.0)


def test_a_lag_started_in_its_steady_state_reads_its_input():
    b = lag(0.02, steady_input=0.3)
    assert b.output(b.x0) == pytest.approx(0.3, rel=2e-16)
    assert b.derivatives(b.x0, 0.3) == [pytest.approx(0.0, abs=1e-15)]


def test_sums_fold_from_negative_zero_as_rust_does():
    # Rust's f64 Sum starts from -0.0 (rustc 1.95): -0.0 + -0.0 = -0.0, where Python's
    # sum() gives 0 + -0.0 = +0.0.
    neg = struct.pack("<d", -0.0)
    assert struct.pack("<d", fsum([])) == neg
    assert struct.pack("<d", fsum([-0.0, -0.0])) == neg
    assert struct.pack("<d", sum([-0.0, -0.0])) != neg
    assert signed_sum((1.0, -1.0), (2.5, 0.5)) == 2.0


def test_interpolation_is_linear_and_held_at_the_ends():
    # R7' K_p: 0.20 below 400 psf (19152 Pa), 0.10 above 500 psf (23940 Pa).
    bp, k = [19152.0, 23940.0], [0.20, 0.10]
    assert interp1(bp, k, 1000.0) == 0.20
    assert interp1(bp, k, 1e6) == 0.10
    assert interp1(bp, k, (19152.0 + 23940.0) / 2) == pytest.approx(0.15, rel=1e-15)
    assert interp1([1.0], [7.0], 99.0) == 7.0


def test_clamp_and_the_integrators_anti_windup():
    assert clamp(3.0, -1.0, 1.0) == 1.0 and clamp(-3.0, -1.0, 1.0) == -1.0
    i = Integrator(2.0, -1.0, 1.0)
    assert i.derivatives([1.5], 1.0) == [0.0]  # beyond the top and driven further: stops
    assert i.derivatives([1.5], -1.0) == [-2.0]  # driven back: integrates
    assert i.derivatives([1.0], 1.0) == [2.0]  # at the limit exactly: RK4 step stays exact
    assert i.output([1.5]) == 1.0 and i.project([-3.0]) == [-1.0]


# ---------------------------------------------------------------- the roll law


def roll_node(tmp_path, set_=""):
    p = tmp_path / "s.toml"
    p.write_text(
        f"""
[run]
name = "t"
dt_s = 0.01
t_end_s = 1.0
[[node]]
name = "fcs"
discipline = "fcs"
module = "diagram"
inputs = {{ pilot = "pilot/commands", state = "rigid/state", air = "aero/loads" }}
[node.params]
diagram = "x.toml"
set = {{ {set_} }}
"""
    )
    return NodeConfig(p, "fcs")


def inputs(p_cmd_rad_s, p_rad_s, qbar_pa=18000.0):
    from asesim_node import wire

    state = {n: 0.0 for n, _ in wire.FIELDS["RigidBodyState"]}
    state.update(velocity_body_m_s=[0.0] * 3, body_from_ned=[1.0, 0.0, 0.0, 0.0], position_ned_m=[0.0] * 3, p_rad_s=p_rad_s)
    air = {n: 0.0 for n, _ in wire.FIELDS["AeroLoads"]}
    air.update({k: [0.0] * 3 for k, t in wire.FIELDS["AeroLoads"] if t != "f64"})
    air["qbar_pa"] = qbar_pa
    pilot = {"nz_cmd_g": 0.0, "roll_rate_cmd_rad_s": p_cmd_rad_s, "pedal_rad": 0.0, "throttle": 0.5}
    return {"pilot": ("PilotCommands", pilot), "state": ("RigidBodyState", state), "air": ("AeroLoads", air)}


def fly(node, steps, u):
    """The law alone under constant inputs; its stage-1 surfaces and signals."""
    from f16_roll import F16Roll

    p = Participant("fcs", F16Roll(node), 0.0, node.dt_s, steps)
    outs = []
    while True:
        k, s = p.position()
        for port, (kind, f) in u.items():
            p.deliver(port, k, s, kind, f)
        out, done = p.advance()
        outs += [o for o in out if o[2] == 1]
        if done:
            return outs


def test_the_roll_law_settles_at_kp_times_the_rate_error(tmp_path):
    # R6-R8 at steady state (every filter's DC gain 1): da = K_p (p - p_cmd) deg, with
    # K_p = 0.12 deg per deg/s below 400 psf; the stabilator is the held trim, the
    # throttle the pilot's. 3 s is 30 time constants of the slowest filter (R3, 0.1 s):
    # 1e-9 of the 0.34 deg.
    node = roll_node(tmp_path, "dh_trim_rad = -0.03")
    outs = fly(node, 300, inputs(0.05, 0.01))
    surf = [o[4] for o in outs if o[0] == "surfaces"][-1]
    sig = [o[4] for o in outs if o[0] == "signals"][-1]
    want_deg = 0.12 * (57.29577951308232 * 0.01 - 57.29577951308232 * 0.05)
    assert sig["values"][3] == pytest.approx(want_deg, abs=1e-9)
    assert surf["aileron_rad"] == pytest.approx(want_deg * 0.017453292519943295, abs=1e-11)
    assert (surf["elevator_rad"], surf["rudder_rad"], surf["throttle"]) == (-0.03, 0.0, 0.5)


def test_the_flaperons_move_at_their_80_deg_s_rate_limit(tmp_path):
    # A large command: 20.2 (cmd - pos) exceeds 80 deg/s, so each flaperon moves at
    # exactly 80 deg/s (R11) until near the command: da changes 0.8 deg per 10 ms step.
    node = roll_node(tmp_path, "kp_low = 0.2")
    outs = fly(node, 100, inputs(0.0, 1.0))
    da = [o[4]["values"][3] for o in outs if o[0] == "signals"]
    steps = [b - a for a, b in zip(da, da[1:])]
    assert steps[2:6] == [pytest.approx(0.8, rel=1e-12)] * 4
    # Then it settles on the command, within the +-21.5 deg limiter (R8) here:
    # 0.2 * 57.3 = 11.5 deg (1 s is 20 actuator time constants: 1e-6 of it).
    assert da[-1] == pytest.approx(0.2 * 57.29577951308232, rel=1e-6)


def test_unknown_law_parameters_are_named(tmp_path):
    from f16_roll import F16Roll

    from asesim_node import ScenarioError

    with pytest.raises(ScenarioError, match="params.set: unknown parameter.*kp_mid"):
        F16Roll(roll_node(tmp_path, "kp_mid = 1.0"))
