"""`asesim-py-node FILE.py:Class --scenario S --node N [zenoh options]`: runs a module
class as a node of a scenario, in place of that node's Rust binary (same options)."""

import argparse
import importlib
import importlib.util
import os
import sys

from .node import run
from .participant import Module


class SpecError(Exception):
    pass


def load_class(spec):
    """The class named by `path/to/file.py:Class` or `package.module:Class`."""
    if ":" not in spec:
        raise SpecError(f"'{spec}': expected FILE.py:Class or package.module:Class")
    where, cls_name = spec.rsplit(":", 1)
    if where.endswith(".py"):
        if not os.path.isfile(where):
            raise SpecError(f"'{where}': no such file")
        name = "asesim_user_" + os.path.splitext(os.path.basename(where))[0]
        s = importlib.util.spec_from_file_location(name, where)
        if s is None or s.loader is None:
            raise SpecError(f"'{where}': cannot be loaded as a Python module")
        mod = importlib.util.module_from_spec(s)
        sys.modules[name] = mod
        s.loader.exec_module(mod)
    else:
        mod = importlib.import_module(where)
    cls = getattr(mod, cls_name, None)
    if not (isinstance(cls, type) and issubclass(cls, Module)):
        raise SpecError(f"'{where}' has no class '{cls_name}' derived from asesim_node.Module")
    return cls


def main(argv=None):
    ap = argparse.ArgumentParser(prog="asesim-py-node", description=__doc__.splitlines()[0])
    ap.add_argument("module", help="the module class: path/to/file.py:Class or package.module:Class")
    ap.add_argument("--scenario", required=True, help="the scenario file every process of the run loads")
    ap.add_argument("--node", required=True, help="the node of the scenario this process runs")
    ap.add_argument("--run-id", help="the run id (default: the scenario's run.name)")
    ap.add_argument("--mode", default="peer", choices=["peer", "client"])
    ap.add_argument("--connect", action="append", default=[], metavar="ENDPOINT")
    ap.add_argument("--listen", action="append", default=[], metavar="ENDPOINT")
    ap.add_argument("--zenoh-config", metavar="FILE.json5", help="a zenoh configuration file (the options above override it)")
    ap.add_argument("--key-file", help="the run key (64 hex digits); default: $ASESIM_RUN_KEY")
    args = ap.parse_args(argv)
    try:
        cls = load_class(args.module)
    except SpecError as e:
        print(f"asesim-py-node: error: {e}", file=sys.stderr)
        return 2
    except Exception as e:  # noqa: BLE001 - the user's module failed to import: say which
        print(f"asesim-py-node: error: cannot load {args.module}: {type(e).__name__}: {e}", file=sys.stderr)
        return 2
    return run(cls, args.scenario, args.node, args.run_id, args.mode, args.connect, args.listen, args.zenoh_config, args.key_file)


if __name__ == "__main__":
    sys.exit(main())
