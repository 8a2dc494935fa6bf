"""Block arithmetic of the `fcs` crate (nodes/fcs/src/blocks.rs, linear.rs, table.rs),
operation for operation, so that a control law written in Python with these gives the
bits the Rust diagram gives: sums fold from -0.0 left to right as Rust's
`Iterator::sum` of f64 does (never Python's `sum`, which starts from integer 0 and, from
Python 3.12, compensates), transfer functions are realized in the same controllable
canonical form, limits clamp as `f64::clamp`.
"""


def fsum(values):
    """Sum from -0.0, left to right (Rust's `Iterator::<Item = f64>::sum`)."""
    s = -0.0
    for v in values:
        s += v
    return s


def signed_sum(signs, inputs):
    """A `sum` block: the inputs, each times its sign (+1.0 / -1.0)."""
    return fsum(s * v for s, v in zip(signs, inputs))


def clamp(x, lo, hi):
    """f64::clamp: NaN passes through."""
    if x < lo:
        return lo
    if x > hi:
        return hi
    return x


def interp1(bp, values, x):
    """table::interp1: linear between breakpoints, held at the end values."""
    if len(bp) == 1:
        return values[0]
    n = len(bp)
    if x <= bp[0]:
        i, f = 0, 0.0
    elif x >= bp[n - 1]:
        i, f = n - 2, 1.0
    else:
        i = max(j for j in range(n) if bp[j] <= x)
        f = (x - bp[i]) / (bp[i + 1] - bp[i])
    return (1.0 - f) * values[i] + f * values[i + 1]


def _trim(p):
    for i, c in enumerate(p):
        if c != 0.0:
            return list(p[i:])
    return list(p[-1:])


class Lti:
    """A SISO transfer function num(s)/den(s) (descending powers) in the controllable
    canonical form of linear::realize:

        x_i' = x_{i+1} (i < n),   x_n' = -a_0 x_1 - ... - a_{n-1} x_n + u
        y = (b_0 - b_n a_0) x_1 + ... + (b_{n-1} - b_n a_{n-1}) x_n + b_n u

    with `x0` its initial state (zeros, or the steady state of a constant input)."""

    def __init__(self, num, den, steady_input=None):
        den, num = _trim(den), _trim(num)
        if not den or den[0] == 0.0:
            raise ValueError("the denominator's leading coefficient is 0")
        if len(num) > len(den):
            raise ValueError("improper transfer function")
        n = len(den) - 1
        lead = den[0]
        a = [den[n - i] / lead for i in range(n)]
        b = [0.0] * (n + 1)
        for k, c in enumerate(reversed(num)):
            b[k] = c / lead
        bn = b[n]
        self.n = n
        self.A = [[0.0] * n for _ in range(n)]
        for i in range(n - 1):
            self.A[i][i + 1] = 1.0
        if n > 0:
            for j in range(n):
                self.A[n - 1][j] = -a[j]
        self.B = [0.0] * n
        if n > 0:
            self.B[n - 1] = 1.0
        self.C = [b[j] - bn * a[j] for j in range(n)]
        self.D = bn
        self.x0 = [0.0] * n
        if steady_input is not None and n > 0:
            if n != 1:
                # The Rust side solves A x0 = -B u0 by LU; only the first-order case
                # (a lag or a sensor filter) is spelled out here.
                raise ValueError("steady_input is implemented for first-order blocks only")
            self.x0 = [(-self.B[0] * steady_input) / self.A[0][0]]

    @property
    def feedthrough(self):
        return self.D != 0.0

    def output(self, x, u=None):
        """y at state x (and input u, read only when D != 0)."""
        y = self.D * u if self.D != 0.0 else 0.0
        for cj, xj in zip(self.C, x):
            y += cj * xj
        return y

    def derivatives(self, x, u):
        return [self.B[i] * u + fsum(self.A[i][j] * x[j] for j in range(self.n)) for i in range(self.n)]


def lag(tau_s, gain=1.0, steady_input=None):
    """gain / (tau s + 1) (the fcs `lag` block)."""
    return Lti([gain], [tau_s, 1.0], steady_input)


def second_order(wn_rad_s, zeta, gain=1.0):
    """gain wn^2 / (s^2 + 2 zeta wn s + wn^2) (the fcs `second_order` block)."""
    return Lti([gain * wn_rad_s * wn_rad_s], [1.0, 2.0 * zeta * wn_rad_s, wn_rad_s * wn_rad_s])


class Integrator:
    """x' = k u, output clamp(x, min, max); integration stops while the state is beyond
    a limit and the input drives it further; `project` clamps it at the step end."""

    n = 1

    def __init__(self, k=1.0, lo=float("-inf"), hi=float("inf"), initial=0.0):
        self.k, self.lo, self.hi = k, lo, hi
        self.x0 = [initial]

    def output(self, x):
        return clamp(x[0], self.lo, self.hi)

    def derivatives(self, x, u):
        rate = self.k * u
        if (x[0] > self.hi and rate > 0.0) or (x[0] < self.lo and rate < 0.0):
            return [0.0]
        return [rate]

    def project(self, x):
        return [clamp(x[0], self.lo, self.hi)]
