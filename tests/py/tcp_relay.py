#!/usr/bin/env python3
"""A userspace TCP relay that makes a link slow and unreliable in time, for the
multi-host test (the kernel here has no netem):

    python3 tests/py/tcp_relay.py --listen 10.200.13.1:7448 --to 10.200.13.1:7447 \
        --delay-ms 5 --jitter-ms 2 --outage-at-s 6 --outage-s 0.5 --max-s 120

Every chunk read from one side is written to the other `delay +- jitter` ms later
(uniform jitter, a fixed seed; never before the previous chunk, so the byte stream
stays in order, as TCP's does). From `outage-at-s` after the relay starts, for
`outage-s`, nothing is forwarded in either direction: the link is down, and what was
sent meanwhile arrives when it comes back up, as TCP retransmission delivers it after
a short outage. The relay exits after `max-s` seconds whatever happens (a bounded test
helper), and only ever connects to the one `--to` address.
"""

import argparse
import asyncio
import random
import sys


def hostport(s):
    h, p = s.rsplit(":", 1)
    return h, int(p)


async def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--listen", required=True, type=hostport)
    ap.add_argument("--to", required=True, type=hostport)
    ap.add_argument("--delay-ms", type=float, default=5.0)
    ap.add_argument("--jitter-ms", type=float, default=2.0)
    ap.add_argument("--outage-at-s", type=float, default=None)
    ap.add_argument("--outage-s", type=float, default=0.0)
    ap.add_argument("--max-s", type=float, default=120.0)
    a = ap.parse_args()
    loop = asyncio.get_running_loop()
    t0 = loop.time()
    rng = random.Random(5)
    down = (t0 + a.outage_at_s, t0 + a.outage_at_s + a.outage_s) if a.outage_at_s is not None else None
    held = {"chunks": 0, "bytes": 0}

    async def pipe(reader, writer):
        q = asyncio.Queue()
        last = 0.0

        async def pump_in():
            nonlocal last
            while True:
                data = await reader.read(65536)
                if not data:
                    break
                d = (a.delay_ms + rng.uniform(-a.jitter_ms, a.jitter_ms)) / 1000.0
                last = max(last, loop.time() + max(d, 0.0))
                q.put_nowait((last, data))
            q.put_nowait(None)

        async def pump_out():
            while True:
                item = await q.get()
                if item is None:
                    break
                when, data = item
                if down and down[0] <= when < down[1]:
                    when = down[1]
                    if held["chunks"] == 0:
                        print(f"tcp_relay: link down, holding traffic until t = {down[1] - t0:.2f} s", file=sys.stderr, flush=True)
                    held["chunks"] += 1
                    held["bytes"] += len(data)
                await asyncio.sleep(max(0.0, when - loop.time()))
                writer.write(data)
                await writer.drain()
            writer.close()

        try:
            await asyncio.gather(pump_in(), pump_out())
        except (ConnectionError, OSError):
            writer.close()

    async def handle(cr, cw):
        try:
            sr, sw = await asyncio.open_connection(*a.to)
        except OSError as e:
            print(f"tcp_relay: cannot reach {a.to}: {e}", file=sys.stderr)
            cw.close()
            return
        await asyncio.gather(pipe(cr, sw), pipe(sr, cw))

    server = await asyncio.start_server(handle, *a.listen)
    print(f"tcp_relay: {a.listen} -> {a.to}, {a.delay_ms} +- {a.jitter_ms} ms, outage {down and (down[0] - t0, a.outage_s)}", file=sys.stderr, flush=True)
    async with server:
        try:
            await asyncio.wait_for(server.serve_forever(), timeout=a.max_s)
        except (asyncio.TimeoutError, asyncio.CancelledError):
            pass
    print(f"tcp_relay: held {held['chunks']} chunks ({held['bytes']} bytes) during the outage", file=sys.stderr, flush=True)


if __name__ == "__main__":
    try:
        asyncio.run(main())
    except KeyboardInterrupt:
        pass
