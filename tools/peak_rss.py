#!/usr/bin/env python3
"""Peak resident memory (VmHWM) of a command and of every process it starts.

Runs COMMAND, reads /proc/<pid>/status of it and of all its descendants every
--interval seconds until it exits, and prints per process (named by its executable and,
for asesim's node binaries, the node it runs) the highest VmHWM seen. VmHWM is the
kernel's own high-water mark of the resident set, so a sample between two polls is not
lost; only what a process adds in its last --interval before it exits can be. Used for
BENCHMARKS.md "Memory (issue 14)":

    tools/peak_rss.py -- target/release/asesim run --in-process configs/scenarios/f16_complete.toml --out /tmp/c.mcap
    tools/peak_rss.py -- target/release/asesim run configs/scenarios/f16_complete.toml --out /tmp/c.mcap

Exit status: that of COMMAND. Standard library only (Linux /proc).
"""

import argparse
import os
import subprocess
import sys
import time


def children(pid):
    """Direct children of pid (every thread's children file)."""
    out = []
    try:
        for tid in os.listdir(f"/proc/{pid}/task"):
            try:
                with open(f"/proc/{pid}/task/{tid}/children") as f:
                    out.extend(int(x) for x in f.read().split())
            except OSError:
                pass
    except OSError:
        pass
    return out


def status_kb(pid, field):
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith(field + ":"):
                    return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return None


def label(pid):
    """Executable name, and the node of an asesim node binary (its --node/--name)."""
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            argv = [a.decode(errors="replace") for a in f.read().split(b"\0") if a]
    except OSError:
        return None
    if not argv:
        return None
    name = os.path.basename(argv[0])
    for i, a in enumerate(argv[:-1]):
        if a in ("--node", "--name", "--nodes"):
            return f"{name} {argv[i + 1]}"
    if len(argv) > 1 and name == "asesim":
        return f"{name} {argv[1]}"
    return name


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--interval", type=float, default=0.01, help="seconds between polls")
    ap.add_argument("command", nargs=argparse.REMAINDER)
    a = ap.parse_args()
    cmd = a.command[1:] if a.command[:1] == ["--"] else a.command
    if not cmd:
        ap.error("no command")
    p = subprocess.Popen(cmd)
    peak = {}  # pid -> [label, VmHWM kB]
    while True:
        todo, seen = [p.pid], set()
        while todo:
            pid = todo.pop()
            if pid in seen:
                continue
            seen.add(pid)
            hwm = status_kb(pid, "VmHWM")
            if hwm is not None:
                entry = peak.setdefault(pid, [None, 0])
                # Read again at every poll: a child polled between fork and exec still
                # shows its parent's command line.
                entry[0] = label(pid) or entry[0]
                entry[1] = max(entry[1], hwm)
            todo.extend(children(pid))
        if p.poll() is not None:
            break
        time.sleep(a.interval)
    print(f"{'pid':>8}  {'peak RSS (VmHWM)':>18}  process", file=sys.stderr)
    for pid, (name, kb) in sorted(peak.items()):
        print(f"{pid:>8}  {kb / 1024:>15.1f} MB  {name}", file=sys.stderr)
    return p.returncode


if __name__ == "__main__":
    sys.exit(main())
