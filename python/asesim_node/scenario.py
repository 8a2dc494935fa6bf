"""What a node reads of the scenario file: the run (name, t0, dt) and its own entry
(inputs wiring and params), checked against the module's declarations."""

import os
import tomllib


class ScenarioError(Exception):
    """A scenario that does not fit the node: the text names the file and the field."""


class NodeConfig:
    """One node of a scenario, as a module sees it.

    * ``name``: the node's name; ``params``: its ``[node.params]`` table (a dict);
    * ``inputs``: ``{port: (sender node, sender port)}`` from its ``inputs`` table;
    * ``dir``: the scenario file's folder (resolve relative paths against it);
    * ``run_name``, ``t0_s``, ``dt_s``, ``t_end_s``: from ``[run]``;
    * ``may_end_early``: the scenario has ``[run.stop_on_divergence]``.
    """

    def __init__(self, path, name):
        self.path = str(path)
        try:
            with open(path, "rb") as f:
                s = tomllib.load(f)
        except OSError as e:
            raise ScenarioError(f"{path}: cannot read the scenario: {e}") from e
        except tomllib.TOMLDecodeError as e:
            raise ScenarioError(f"{path}: not valid TOML: {e}") from e
        run = s.get("run")
        if not isinstance(run, dict):
            raise ScenarioError(f"{path}: no [run] table")
        self.run_name = self._field(run, "name", str, "run.name")
        self.dt_s = float(self._field(run, "dt_s", (int, float), "run.dt_s"))
        self.t0_s = float(run.get("t0_s", 0.0))
        self.t_end_s = float(self._field(run, "t_end_s", (int, float), "run.t_end_s"))
        self.may_end_early = "stop_on_divergence" in run
        nodes = s.get("node", [])
        entry = next((n for n in nodes if isinstance(n, dict) and n.get("name") == name), None)
        if entry is None:
            names = ", ".join(str(n.get("name")) for n in nodes if isinstance(n, dict))
            raise ScenarioError(f"{path}: the scenario has no node '{name}' (it has {names})")
        self.name = name
        self.discipline = entry.get("discipline")
        self.module = entry.get("module")
        self.params = entry.get("params", {})
        self.inputs = {}
        for port, src in entry.get("inputs", {}).items():
            if not isinstance(src, str) or src.count("/") != 1:
                raise ScenarioError(f"{path}: node '{name}' field inputs.{port}: expected \"node/port\", got {src!r}")
            a, b = src.split("/")
            self.inputs[port] = (a, b)
        self.dir = os.path.dirname(os.path.abspath(path))

    def _field(self, table, key, ty, where):
        v = table.get(key)
        if not isinstance(v, ty) or isinstance(v, bool):
            raise ScenarioError(f"{self.path}: field {where}: missing or of the wrong type ({v!r})")
        return v

    def check(self, module_cls):
        """The scenario's wiring of this node against what the module declares."""
        want = list(module_cls.inputs)
        have = list(self.inputs)
        for p in have:
            if p not in want:
                raise ScenarioError(f"{self.path}: node '{self.name}' field inputs.{p}: {module_cls.__name__} has no input '{p}' (it has {', '.join(want) or 'none'})")
        for p in want:
            if p not in have:
                raise ScenarioError(f"{self.path}: node '{self.name}': input '{p}' of {module_cls.__name__} is not wired (add inputs.{p} = \"node/port\")")

    def param(self, key, default=None, where="params"):
        """A number of the node's params (or ``default``), named in the error."""
        v = self.params.get(key, default)
        if v is None:
            raise ScenarioError(f"{self.path}: node '{self.name}' field {where}.{key}: missing")
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ScenarioError(f"{self.path}: node '{self.name}' field {where}.{key}: expected a number, got {v!r}")
        return float(v)
