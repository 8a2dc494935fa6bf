"""The staged RK4 protocol for one module, as a state machine with no I/O: the Python
twin of nodes/lockstep/src/participant.rs, operation for operation, so that a module
written here integrates to the same bits as the Rust runner would give it.

A bus hands the participant every input it receives (`deliver`, stamped with step and
stage; early ones are kept until their stage) and publishes what `advance` returns.
Every evaluation happens at a stamped stage with the inputs of exactly that stamp, so
the result does not depend on when or in which order messages arrive.
"""

from collections import namedtuple

# The fraction of the step at which each RK4 stage is evaluated.
STAGE_FRACTION = (0.0, 0.5, 0.5, 1.0)

Ctx = namedtuple("Ctx", "step stage t_s dt_s")
Ctx.__doc__ = "Where an evaluation is: step k, RK4 stage 1..4, its time t_s (s) and the step dt_s (s)."


class RunError(Exception):
    """A failure of the run, naming the node and, where there is one, the step, the
    stage and the port or state."""


class ModuleError(RunError):
    """A module's own failure (raise it from output/derivatives/end_step)."""


def stage_time(t0_s, dt_s, k, frac):
    """t0 + (k + frac) dt: time is an integer step, never accumulated (lockstep
    scenario::stage_time)."""
    return t0_s + (float(k) + frac) * dt_s


class Module:
    """What a user writes: one class per discipline.

    Declarations (class attributes, in port order):

    * ``inputs``: ``{port: payload type}``, e.g. ``{"a": "MassState"}``;
    * ``outputs``: ``{port: (payload type, [inputs it depends on directly])}``: the
      feedthrough of each output (an output of states only lists none);
    * ``states``: the names of the continuous states, integrated by the staged RK4.

    Methods (``ctx`` is a ``Ctx``, ``x`` the list of states at this stage, ``u`` the
    inputs of this stamp by port, each a dict of its fields):

    * ``initial_state()``: the states at t0 (default: zeros);
    * ``output(port, ctx, x, u)``: the fields of output ``port``; ``u`` holds exactly
      the inputs the port declares in its feedthrough;
    * ``derivatives(ctx, x, u)``: the list of state derivatives (every input present);
    * ``end_step(ctx, x, u)``: the step-boundary update (discrete states, clamps),
      with ``ctx`` and ``u`` of stage 1 of the step just done and ``x`` the states at
      its end; may change ``x`` in place or return a new list.

    ``__init__(self, node)`` gets the node's ``NodeConfig`` (its name, its ``params``
    table of the scenario, the scenario's folder, ``t0_s``, ``dt_s``); keep discrete
    states as attributes and change them only in ``end_step``.
    """

    inputs = {}
    outputs = {}
    states = []

    def __init__(self, node):
        self.node = node

    def initial_state(self):
        return [0.0] * len(self.states)

    def output(self, port, ctx, x, u):
        raise ModuleError(f"{type(self).__name__} declares output '{port}' but does not compute it")

    def derivatives(self, ctx, x, u):
        return [0.0] * len(x)

    def end_step(self, ctx, x, u):
        return None


class Inputs(dict):
    """The inputs an evaluation may read: a missing one is named, not a KeyError."""

    def __init__(self, values, what):
        super().__init__(values)
        self.what = what

    def __missing__(self, port):
        raise ModuleError(f"{self.what} reads input '{port}', which it does not have (declare it in the output's feedthrough)")


class Participant:
    """One module under the staged RK4 protocol, over steps 0..=last_step of dt_s
    from t0_s (the last step evaluates outputs only)."""

    def __init__(self, name, module, t0_s, dt_s, last_step):
        self.name = name
        self.module = module
        self.t0_s = float(t0_s)
        self.dt_s = float(dt_s)
        self.last_step = int(last_step)
        self.input_names = list(module.inputs)
        self.input_kinds = [module.inputs[n] for n in self.input_names]
        self.input_index = {n: i for i, n in enumerate(self.input_names)}
        self.output_names = []
        self.output_kinds = []
        self.feedthrough = []
        for port, decl in module.outputs.items():
            try:
                kind, reads = decl
            except (TypeError, ValueError) as e:
                raise RunError(f"node '{name}': output '{port}' must be declared (payload type, [inputs]), got {decl!r}") from e
            for r in reads:
                if r not in self.input_index:
                    raise RunError(f"node '{name}': output '{port}' feeds through from '{r}', which is not one of its inputs ({', '.join(self.input_names) or 'none'})")
            self.output_names.append(port)
            self.output_kinds.append(kind)
            self.feedthrough.append([self.input_index[r] for r in reads])
        self.state_names = list(module.states)
        x0 = [float(v) for v in module.initial_state()]
        if len(x0) != len(self.state_names):
            raise RunError(f"node '{name}': protocol error: module names {len(self.state_names)} states but starts with {len(x0)}")
        n = len(x0)
        self.x0 = x0
        self.xs = list(x0)
        self.k = [[0.0] * n for _ in range(4)]
        self.step = 0
        self.stage = 1
        self.current = [None] * len(self.input_names)
        self.stage1 = [None] * len(self.input_names)
        self.published = [False] * len(self.output_names)
        self.early = {}
        self.granted = self.last_step
        self.finished = False
        self._check_finite(0)

    def position(self):
        return self.step, self.stage

    def grant(self, up_to_step):
        """Allows steps up to `up_to_step` to begin (real-time pacing)."""
        self.granted = min(int(up_to_step), self.last_step)

    def missing_inputs(self):
        """The input ports the current stage still waits for."""
        return [self.input_names[i] for i, v in enumerate(self.current) if v is None]

    def sent_outputs(self):
        """The output ports published at the current stage."""
        return [self.output_names[j] for j, p in enumerate(self.published) if p]

    def _protocol(self, message):
        return RunError(f"node '{self.name}': protocol error: {message}")

    def deliver(self, port, step, stage, kind, fields):
        """A value for input `port` stamped (step, stage); later stamps are kept."""
        i = self.input_index.get(port)
        if i is None:
            raise self._protocol(f"no input port '{port}'")
        if kind != self.input_kinds[i]:
            raise self._protocol(f"input '{port}' got {kind} at step {step} stage {stage}, expected {self.input_kinds[i]}")
        if not (1 <= stage <= 4) or step > self.last_step or (step == self.last_step and stage != 1):
            raise self._protocol(f"input '{port}' stamped step {step} stage {stage}, outside the run (steps 0..={self.last_step}, stages 1..=4)")
        stamp, now = (step, stage), (self.step, self.stage)
        if stamp == now:
            slot = self.current
        elif stamp > now:
            slot = self.early.setdefault(stamp, [None] * len(self.input_names))
        else:
            raise self._protocol(f"input '{port}' stamped step {step} stage {stage} arrived after that stage was done (now at step {self.step} stage {self.stage})")
        if slot[i] is not None:
            raise self._protocol(f"input '{port}' received twice for step {step} stage {stage}")
        slot[i] = fields

    def ctx(self):
        return Ctx(self.step, self.stage, stage_time(self.t0_s, self.dt_s, self.step, STAGE_FRACTION[self.stage - 1]), self.dt_s)

    def _module_error(self, e):
        return RunError(f"node '{self.name}' at step {self.step} stage {self.stage}: {e}")

    def _call(self, f, *args):
        try:
            return f(*args)
        except RunError as e:
            raise self._module_error(e) from e
        except (ArithmeticError, LookupError, TypeError, ValueError) as e:
            raise self._module_error(f"{type(e).__name__}: {e}") from e

    def advance(self):
        """Does every evaluation the inputs at hand allow. Returns (outgoing, finished):
        outgoing is a list of (port, step, stage, kind, fields) to publish in order."""
        out = []
        while True:
            if self.finished:
                return out, True
            if self.stage == 1 and self.step > self.granted:
                return out, False
            ctx = self.ctx()
            all_published = True
            for j, port in enumerate(self.output_names):
                if self.published[j]:
                    continue
                if all(self.current[i] is not None for i in self.feedthrough[j]):
                    u = Inputs({self.input_names[i]: self.current[i] for i in self.feedthrough[j]}, f"output '{port}'")
                    y = self._call(self.module.output, port, ctx, list(self.xs), u)
                    if not isinstance(y, dict):
                        raise self._module_error(f"output '{port}' must be a dict of the fields of {self.output_kinds[j]}, got {type(y).__name__}")
                    out.append((port, self.step, self.stage, self.output_kinds[j], y))
                    self.published[j] = True
                else:
                    all_published = False
            if not all_published:
                return out, False
            if self.step == self.last_step:
                # The last step evaluates outputs only: the state at t_end.
                self.finished = True
                return out, True
            if any(v is None for v in self.current):
                return out, False
            s = self.stage - 1
            u = Inputs({n: self.current[i] for i, n in enumerate(self.input_names)}, "derivatives")
            dx = self._call(self.module.derivatives, ctx, list(self.xs), u)
            try:
                dx = [float(v) for v in dx]
            except (TypeError, ValueError) as e:
                raise self._module_error(f"derivatives must be a list of numbers: {e}") from e
            if len(dx) != len(self.xs):
                raise self._module_error(f"derivatives gave {len(dx)} values for {len(self.xs)} states")
            self.k[s] = dx
            if self.stage == 1:
                self.stage1, self.current = self.current, self.stage1
            self._next_stage()

    def _next_stage(self):
        h = self.dt_s
        if self.stage in (1, 2):
            f = 0.5 * h
            k = self.k[self.stage - 1]
            self.xs = [x0 + f * ki for x0, ki in zip(self.x0, k)]
            self.stage += 1
        elif self.stage == 3:
            k = self.k[2]
            self.xs = [x0 + h * ki for x0, ki in zip(self.x0, k)]
            self.stage = 4
        else:
            k1, k2, k3, k4 = self.k
            f = h / 6.0
            # The order of the Rust runner: x0 + f * (((k1 + 2 k2) + 2 k3) + k4).
            self.xs = [self.x0[i] + f * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) for i in range(len(self.xs))]
            # The step-boundary update sees the stage-1 context and inputs.
            self.stage = 1
            ctx = self.ctx()
            u = Inputs({n: self.stage1[i] for i, n in enumerate(self.input_names)}, "end_step")
            x = list(self.xs)
            r = self._call(self.module.end_step, ctx, x, u)
            if r is not None:
                x = [float(v) for v in r]
            if len(x) != len(self.xs):
                raise self._module_error(f"end_step gave {len(x)} states for {len(self.xs)}")
            self.x0 = x
            self.step += 1
            self._check_finite(self.step)
            self.xs = list(self.x0)
        self.current = self.early.pop((self.step, self.stage), None) or [None] * len(self.input_names)
        if self.stage == 1:
            self.stage1 = [None] * len(self.input_names)
        self.published = [False] * len(self.output_names)

    def _check_finite(self, step):
        for i, v in enumerate(self.x0):
            if v != v or v in (float("inf"), float("-inf")):
                t_s = stage_time(self.t0_s, self.dt_s, step, 0.0)
                raise RunError(f"node '{self.name}': state '{self.state_names[i]}' is {v} at step {step} (t = {t_s} s)")
