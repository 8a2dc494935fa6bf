"""The roll axis of the F-16 flight-control law (configs/aircraft/f16/fcs/roll.toml,
subsystem `f16_roll`, from shared/reference/f16/fcs_and_modes.md section 2) written
in Python on the node kit, behind the roll-rate gyro (configs/fcs/library.toml
`rate_gyro`): a drop-in replacement for the `fcs` node of
tests/configs/foreign/f16_roll_python.toml, whose Rust twin is the diagram
tests/configs/foreign/f16_roll_law.toml.

    asesim-py-node python/examples/f16_roll.py:F16Roll \
        --scenario tests/configs/foreign/f16_roll_python.toml --node fcs --connect tcp/127.0.0.1:7447

Signals in deg and deg/s as the law is published:

    p_meas = 57.29577951308232 * gyro(p),     gyro = 50/(s+50)           (R4)
    p_cmd,f = 10/(s+10) 57.29577951308232 p_cmd                          (R3)
    p_fb = F_p p_meas if use_fp else p_meas,  F_p = (4s^2+64s+6400)/(s^2+80s+6400) (R5)
    da_cmd = clamp(K_p(qbar) (p_fb - p_cmd,f), +-21.5)                   (R6-R8)
    da_act = servo(da_cmd) if use_servo else da_cmd, servo 52^2/(s^2+2 0.7 52 s+52^2) (R11')
    flaperons: right = act(da_act), left = act(-da_act)                  (R9, R11)
        act: rate = clamp(20.2 (cmd - pos), +-80 deg/s), pos = integral within +-21.5 deg
    da = 0.5 (right - left), aileron_rad = 0.017453292519943295 da

K_p(qbar) is kp_low below 400 psf (19152 Pa) and kp_high above 500 psf (23940 Pa),
linear between. The stabilator is held at `dh_trim_rad`, the rudder at 0, the throttle
is the pilot's. Every filter is a state of the staged RK4 (the fp filter too: it
integrates whether or not the switch passes it, as in the diagram), each block with the
arithmetic of the fcs crate (asesim_node.blocks), so the run is the Rust diagram's bit
for bit.

Parameters: the node's `params.set` table of the scenario (the diagram's overrides),
over the defaults of tests/configs/foreign/f16_roll_law.toml: use_fp, use_servo,
kp_low, kp_high, gyro_tau_s, dh_trim_rad.
"""

from asesim_node import Module, ScenarioError
from asesim_node.blocks import Integrator, Lti, clamp, interp1, lag, second_order, signed_sum

DEG_PER_RAD = 57.29577951308232
RAD_PER_DEG = 0.017453292519943295
# The [params] of tests/configs/foreign/f16_roll_law.toml: a `set` table valid for one is
# valid for the other.
DEFAULTS = dict(use_fp=0.0, use_servo=0.0, kp_low=0.12, kp_high=0.12, gyro_tau_s=0.02, dh_trim_rad=0.0)
# f16_roll's own R11' servo (roll.toml: servo_wn_rad_s, servo_zeta).
SERVO_WN_RAD_S, SERVO_ZETA = 52.0, 0.7
PLUS_PLUS, PLUS_MINUS = (1.0, 1.0), (1.0, -1.0)


class Flaperon:
    """servo1 of configs/fcs/library.toml as f16_flaperon sets it: bandwidth 20.2 rad/s,
    +-21.5 deg, +-80 deg/s."""

    def __init__(self, bandwidth_rad_s=20.2, pos_max=21.5, rate_max=80.0):
        self.bw, self.rate_max = bandwidth_rad_s, rate_max
        self.pos = Integrator(1.0, -pos_max, pos_max, 0.0)

    def rate(self, x, cmd):
        err = signed_sum(PLUS_MINUS, (cmd, self.pos.output(x)))
        return clamp(self.bw * err, -self.rate_max, self.rate_max)


class F16Roll(Module):
    inputs = {"pilot": "PilotCommands", "state": "RigidBodyState", "air": "AeroLoads"}
    outputs = {
        # The surfaces are actuator positions (states): only the throttle feeds through.
        "surfaces": ("ControlInputs", ["pilot"]),
        # The command and the gain schedule (qbar) feed through.
        "signals": ("FcsSignals", ["pilot", "air"]),
    }
    states = [
        "gyro_p.meas.x0",
        "roll.cmd_f.x0",
        "roll.fp.x0",
        "roll.fp.x1",
        "roll.cmd_servo.x0",
        "roll.cmd_servo.x1",
        "roll.act_left.pos.x0",
        "roll.act_right.pos.x0",
    ]
    SIGNAL_NAMES = ["p_cmd_deg [deg/s]", "p_deg [deg/s]", "roll.da_cmd [deg]", "roll.da [deg]"]

    def __init__(self, node):
        super().__init__(node)
        given = node.params.get("set", {})
        unknown = sorted(set(given) - set(DEFAULTS))
        if unknown:
            raise ScenarioError(f"{node.path}: node '{node.name}' field params.set: unknown parameter(s) {', '.join(unknown)} (known: {', '.join(DEFAULTS)})")
        p = dict(DEFAULTS)
        for k, v in given.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ScenarioError(f"{node.path}: node '{node.name}' field params.set.{k}: expected a number, got {v!r}")
            p[k] = float(v)
        self.p = p
        self.gyro = lag(p["gyro_tau_s"], steady_input=0.0)
        self.cmd_f = lag(0.1)
        self.fp = Lti([4.0, 64.0, 6400.0], [1.0, 80.0, 6400.0])
        self.servo = second_order(SERVO_WN_RAD_S, SERVO_ZETA)
        self.left = Flaperon()
        self.right = Flaperon()

    def initial_state(self):
        return self.gyro.x0 + self.cmd_f.x0 + self.fp.x0 + self.servo.x0 + self.left.pos.x0 + self.right.pos.x0

    def _signals(self, x, u, need_cmd):
        """Every signal the outputs and derivatives read, in deg, from the states x
        and the inputs at hand (the command path only when `need_cmd`)."""
        s = {}
        s["gyro"] = self.gyro.output(x[0:1])
        s["p_deg"] = DEG_PER_RAD * s["gyro"]
        s["fp"] = self.fp.output(x[2:4], s["p_deg"])
        s["left"] = self.left.pos.output(x[6:7])
        s["right"] = self.right.pos.output(x[7:8])
        s["da"] = 0.5 * signed_sum(PLUS_MINUS, (s["right"], s["left"]))
        s["servo"] = self.servo.output(x[4:6])
        if need_cmd:
            s["p_cmd_deg"] = DEG_PER_RAD * u["pilot"]["roll_rate_cmd_rad_s"]
            s["cmd_f"] = self.cmd_f.output(x[1:2])
            p_fb = s["fp"] if self.p["use_fp"] >= 0.5 else s["p_deg"]
            err = signed_sum(PLUS_MINUS, (p_fb, s["cmd_f"]))
            kp = interp1([19152.0, 23940.0], [self.p["kp_low"], self.p["kp_high"]], u["air"]["qbar_pa"]) * err
            s["da_cmd"] = clamp(kp, -21.5, 21.5)
            s["da_act"] = s["servo"] if self.p["use_servo"] >= 0.5 else s["da_cmd"]
        return s

    def output(self, port, ctx, x, u):
        if port == "surfaces":
            s = self._signals(x, u, need_cmd=False)
            return {
                "elevator_rad": self.p["dh_trim_rad"],
                "aileron_rad": RAD_PER_DEG * s["da"],
                "rudder_rad": 0.0,
                "throttle": u["pilot"]["throttle"],
            }
        s = self._signals(x, u, need_cmd=True)
        return {"names": list(self.SIGNAL_NAMES), "values": [s["p_cmd_deg"], s["p_deg"], s["da_cmd"], s["da"]]}

    def derivatives(self, ctx, x, u):
        s = self._signals(x, u, need_cmd=True)
        total = signed_sum(PLUS_PLUS, (u["state"]["p_rad_s"], 0.0))  # rigid + elastic (none)
        left_cmd = -1.0 * s["da_act"]
        return (
            self.gyro.derivatives(x[0:1], total)
            + self.cmd_f.derivatives(x[1:2], s["p_cmd_deg"])
            + self.fp.derivatives(x[2:4], s["p_deg"])
            + self.servo.derivatives(x[4:6], s["da_cmd"])
            + self.left.pos.derivatives(x[6:7], self.left.rate(x[6:7], left_cmd))
            + self.right.pos.derivatives(x[7:8], self.right.rate(x[7:8], s["da_act"]))
        )

    def end_step(self, ctx, x, u):
        # The actuators' integrators are clamped to their limits at each step boundary
        # (an RK4 stage may overshoot by a fraction of a step).
        x[6:7] = self.left.pos.project(x[6:7])
        x[7:8] = self.right.pos.project(x[7:8])
