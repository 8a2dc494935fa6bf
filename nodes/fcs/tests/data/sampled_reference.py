#!/usr/bin/env python3
"""Independent computation of a sampled pitch-rate law on a short-period plant.

Writes sampled_reference.csv (beside this file), the table that
nodes/fcs/tests/sampled.rs compares the fcs `[[sampled]]` parts against. Pure Python
(math only), written from the equations below, not from the Rust code:

Plant (short period, rad, rad/s), integrated by classical RK4 at dt = 0.01 s:
    alpha' = ZA alpha + q + ZD de
    q'     = MA alpha + MQ q + MD de
Actuator de = 1/(TAU_A s + 1) applied to the held command: a continuous state
integrated by the same RK4 (cases A, B, D), or, in case C where the whole diagram is
sampled, its zero-order-hold equivalent advanced once per sample.

Law, evaluated at the samples t_j = j T only, from the plant state at t_j:
    r_j   = R_STEP if t_j >= T_STEP else 0           (pitch-rate command)
    qf    = lag 1/(TAU_F s + 1) of q, ZOH-discretized: qf_{j+1} = a qf_j + (1 - a) q_j,
            a = exp(-T/TAU_F); output qf_j (no feedthrough)
    e_j   = r_j - qf_j
    ei    = integrator KI e, forward Euler (the ZOH equivalent): ei_{j+1} = ei_j + KI T e_j
    cmd_j = -KP e_j - ei_j + KQ q_j                  (q_j: direct feedthrough of the sample)
Held command over [t_j, t_j + T): cmd_j with delay "none", cmd_{j-1} (0 before the
first sample) with delay "one_sample".

Columns: case, step k, t_k, alpha_k, q_k, elevator_k (the actuator output at t_k),
each number with 17 significant digits.
"""

import math
import os

DT = 0.01
STEPS = 200
ZA, ZD, MA, MQ, MD = -1.2, -0.2, -4.0, -1.5, -8.0
KP, KI, KQ, TAU_F, TAU_A = 0.5, 2.0, 0.3, 0.05, 0.0495
R_STEP, T_STEP = 0.1, 0.205

# case: (sample period in steps, delay, actuator inside the sampled part)
CASES = {
    "A": (1, "none", False),
    "B": (2, "one_sample", False),
    "C": (2, "none", True),
    "D": (3, "none", False),
}


def f(x, de_cmd, act_discrete):
    alpha, q, act = x
    de = act
    da = ZA * alpha + q + ZD * de
    dq = MA * alpha + MQ * q + MD * de
    dact = 0.0 if act_discrete else (de_cmd - act) / TAU_A
    return [da, dq, dact]


def run(n, delay, act_inside):
    t_s = n * DT
    a_f = math.exp(-t_s / TAU_F)
    a_a = math.exp(-t_s / TAU_A)
    x = [0.0, 0.0, 0.0]
    qf = 0.0
    ei = 0.0
    prev_cmd = 0.0
    held = 0.0
    rows = []
    for k in range(STEPS + 1):
        t = k * DT
        rows.append((k, t, x[0], x[1], x[2]))
        if k == STEPS:
            break
        if k % n == 0:
            tj = t
            r = R_STEP if tj >= T_STEP else 0.0
            e = r - qf
            cmd = -KP * e - ei + KQ * x[1]
            held = cmd if delay == "none" else prev_cmd
            prev_cmd = cmd
            qf = a_f * qf + (1.0 - a_f) * x[1]
            ei = ei + KI * t_s * e
            if act_inside:
                # The actuator's output, held over the sample, is its state at t_j; it
                # advances by its ZOH equivalent from this sample's command.
                act_next = a_a * x[2] + (1.0 - a_a) * cmd
        # RK4 over the step with the command held.
        k1 = f(x, held, act_inside)
        x2 = [xi + 0.5 * DT * ki for xi, ki in zip(x, k1)]
        k2 = f(x2, held, act_inside)
        x3 = [xi + 0.5 * DT * ki for xi, ki in zip(x, k2)]
        k3 = f(x3, held, act_inside)
        x4 = [xi + DT * ki for xi, ki in zip(x, k3)]
        k4 = f(x4, held, act_inside)
        x = [
            xi + DT / 6.0 * (a + 2.0 * b + 2.0 * c + d)
            for xi, a, b, c, d in zip(x, k1, k2, k3, k4)
        ]
        if act_inside and (k + 1) % n == 0:
            x[2] = act_next
    return rows


def main():
    out = os.path.join(os.path.dirname(os.path.abspath(__file__)), "sampled_reference.csv")
    with open(out, "w") as fh:
        fh.write("# written by nodes/fcs/tests/data/sampled_reference.py; do not edit\n")
        fh.write("case,k,t_s,alpha_rad,q_rad_s,elevator_rad\n")
        for name, (n, delay, inside) in CASES.items():
            for k, t, al, q, de in run(n, delay, inside):
                fh.write(f"{name},{k},{t:.17g},{al:.17g},{q:.17g},{de:.17g}\n")


if __name__ == "__main__":
    main()
