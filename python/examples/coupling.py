"""The oscillator's `coupling` node (configs/scenarios/oscillator.toml) on the kit: a
pure feedthrough spring-damper between two masses, a drop-in replacement for
`asesim-oscillator --node coupling`:

    asesim-py-node python/examples/coupling.py:Coupling \
        --scenario configs/scenarios/oscillator.toml --node coupling --connect tcp/127.0.0.1:7447

The force is the IEEE 754 double arithmetic of oscillator::Coupling::output in the
same order, f_a = k (x_b - x_a) + c (v_b - v_a), f_b = -f_a (neither rustc nor CPython
fuses a*b + c), so the recording is the Rust node's bit for bit (tests/foreign_node.rs).
"""

from asesim_node import Module, ScenarioError


class Coupling(Module):
    inputs = {"a": "MassState", "b": "MassState"}
    outputs = {
        "force_on_a": ("Force1D", ["a", "b"]),
        "force_on_b": ("Force1D", ["a", "b"]),
    }
    states = []

    def __init__(self, node):
        super().__init__(node)
        self.k_n_m = node.param("stiffness_n_m")
        self.c_n_s_m = node.param("damping_n_s_m", 0.0)
        for name, v in (("stiffness_n_m", self.k_n_m), ("damping_n_s_m", self.c_n_s_m)):
            if not v >= 0.0:
                raise ScenarioError(f"{node.path}: node '{node.name}' field params.{name}: must be >= 0, got {v}")

    def output(self, port, ctx, x, u):
        a, b = u["a"], u["b"]
        # Tension of the coupling pulls a toward b.
        f_on_a = self.k_n_m * (b["position_m"] - a["position_m"]) + self.c_n_s_m * (b["velocity_m_s"] - a["velocity_m_s"])
        return {"force_n": f_on_a if port == "force_on_a" else -f_on_a}
