#!/usr/bin/env python3
"""A stranger on a run's network: puts, on a run's data key, a MassState envelope of a
foreign schema version (which, delivered, stops the run), COUNT times, PERIOD_S apart.
Used by the access-control test (tests/multihost.rs).

    python3 tests/py/stranger.py --connect tcp/10.200.13.1:7447 --run RUN --count 20
"""

import argparse
import json
import sys
import time

import zenoh

from asesim_node import wire as w  # the Python node kit (pip install ./python)

ap = argparse.ArgumentParser()
ap.add_argument("--connect", required=True)
ap.add_argument("--run", required=True)
ap.add_argument("--count", type=int, default=20)
ap.add_argument("--period-s", type=float, default=0.05)
a = ap.parse_args()
conf = zenoh.Config()
conf.insert_json5("mode", '"client"')
conf.insert_json5("connect/endpoints", json.dumps([a.connect]))
conf.insert_json5("scouting/multicast/enabled", "false")
s = zenoh.open(conf)
k = w.data_key(a.run, "mass_a", "state", 1)
state = {"position_m": 9.0, "velocity_m_s": 9.0}
msg = w.envelope(a.run, 1_000_000, 1, "MassState", state, version=w.SCHEMA_VERSION + 1)
for _ in range(a.count):
    s.put(k, msg)
    time.sleep(a.period_s)
print(f"stranger: put {a.count} messages on {k}", file=sys.stderr, flush=True)
s.close()
