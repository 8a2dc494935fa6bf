"""asesim node kit: write one class (inputs, outputs, states; output(), derivatives(),
end_step()) and run it as a node of any asesim scenario:

    asesim-py-node my_law.py:MyLaw --scenario S.toml --node fcs --connect tcp/HOST:7447

See python/README.md."""

from .participant import Ctx, Module, ModuleError, Participant, RunError, stage_time
from .scenario import NodeConfig, ScenarioError

__all__ = ["Ctx", "Module", "ModuleError", "NodeConfig", "Participant", "RunError", "ScenarioError", "stage_time", "run"]


def run(*args, **kwargs):
    """asesim_node.node.run (imports zenoh only when a node is run)."""
    from .node import run as _run

    return _run(*args, **kwargs)
