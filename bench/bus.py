"""``pad bench bus``: PAD's bus layer against raw ``zenoh`` + ``msgpack``, two processes, same run.

The parent hosts the rendezvous (a Zenoh router, as ``pad up`` does) and publishes; a child process
subscribes. Each figure is measured for both stacks, alternately, ``--repeats`` times (median):

- throughput: ``--count`` ~200 B messages back to back with blocking congestion control, from the
  first put to the child's report that the last one arrived.
  raw = ``msgpack.packb(dict)`` of the header fields and the array's ``tobytes()`` → ``put`` →
  callback ``msgpack.unpackb`` (no validation, no numpy on the receiving side);
  PAD bus = ``Publisher.put(Tick)`` (header stamped) → callback ``schemas.decode`` (validated);
  PAD actor = the same into an asyncio actor's bounded inbox (``Node.messages()``).
- round trip: ping → echo → pong, paced at 20 Hz and back to back; raw echo re-packs the unpacked
  map, PAD's echo is the ``relay`` actor (decode, validate, re-encode, asyncio).
"""
from __future__ import annotations

import asyncio
import json
import os
import statistics
import subprocess
import sys
import threading
import time

import msgpack
import numpy as np
import zenoh

from pad import schemas as S
from pad.bus import BusConfig, Publisher, open_session, raw_publisher
from pad.provenance import environment

KEY, REPLY, DONE = "pad/bench/ping", "pad/bench/pong", "pad/bench/done"


def _raw_msg(i: int, values: bytes) -> dict:
    return {"schema": "pad.Tick", "v": 1, "src": "bench", "seq": i, "t_src": time.time_ns(),
            "t_pub": time.time_ns(), "n": i, "values": {"dtype": "<f8", "shape": [16], "data": values}}


# --- child --------------------------------------------------------------------------------------

def child(mode: str, endpoint: str, count: int) -> None:
    if mode in ("actor-sink", "pad-echo"):
        from pad.actors import relay
        from pad.actors.runtime import serve

        async def sink(node, _cfg):
            node.subscribe(KEY, S.Tick)
            done = node.publisher(DONE, S.Tick)
            await node.ready()
            n = 0
            async for _k, _h, _m in node.messages():
                n += 1
                if n == count:
                    done.put(S.Tick(n=n, values=np.zeros(16)))
                    n = 0

        run, cfg = ((sink, None) if mode == "actor-sink" else
                    (relay.run, relay.Config(in_key=KEY, out_key=REPLY)))
        bus = BusConfig.for_actor(connect=(endpoint,))
        asyncio.run(serve(run, cfg, name=f"bench-{mode}", kind=mode, bus=bus, wait_for_start=False))
        return

    session = open_session(BusConfig.for_actor(connect=(endpoint,)))
    done_pub = raw_publisher(session, DONE)
    reply = raw_publisher(session, REPLY)
    n = [0]

    if mode in ("raw-sink", "pad-sink"):
        def raw(payload):
            msgpack.unpackb(payload)

        def pad(payload):
            S.decode(payload, KEY, (S.Tick,))

        decode = raw if mode == "raw-sink" else pad

        def cb(s):
            decode(s.payload.to_bytes())
            n[0] += 1
            if n[0] == count:
                n[0] = 0
                done_pub.put(b"done")
    elif mode == "raw-echo":
        def cb(s):
            reply.put(msgpack.packb(msgpack.unpackb(s.payload.to_bytes())))
    else:
        raise SystemExit(f"unknown child mode {mode}")
    sub = session.declare_subscriber(KEY, cb)
    session.liveliness().declare_token(f"pad/alive/bench-{mode}")
    stop = threading.Event()
    import signal
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    stop.wait()
    sub.undeclare()
    session.close()


# --- parent -------------------------------------------------------------------------------------

class _Child:
    def __init__(self, session: zenoh.Session, mode: str, endpoint: str, count: int):
        self.proc = subprocess.Popen([sys.executable, "-m", "pad.bench.bus", "--child", mode,
                                      endpoint, str(count)], stdin=subprocess.DEVNULL)
        name = f"bench-{mode}"
        got = threading.Event()
        tok = session.liveliness().declare_subscriber(f"pad/alive/{name}", lambda s: got.set(),
                                                      history=True)
        if not got.wait(30):
            raise RuntimeError(f"bench child {mode} did not come up")
        tok.undeclare()
        time.sleep(0.3)  # subscriber declarations reach the publisher

    def close(self) -> None:
        self.proc.terminate()
        self.proc.wait(10)


def _throughput(session, mode: str, endpoint: str, count: int, pad_pub: bool) -> float:
    ch = _Child(session, mode, endpoint, count)
    try:
        done = threading.Event()
        sub = session.declare_subscriber(DONE, lambda s: done.set())
        values = np.random.default_rng(0).standard_normal(16)
        if pad_pub:
            pub = Publisher(session, KEY, S.Tick, "bench")
            time.sleep(0.2)
            t0 = time.perf_counter()
            for i in range(count):
                pub.put(S.Tick(n=i, values=values))
        else:
            pub = raw_publisher(session, KEY)
            time.sleep(0.2)
            t0 = time.perf_counter()
            for i in range(count):   # a sensor serialises its array every frame, as PAD does
                pub.put(msgpack.packb(_raw_msg(i, values.tobytes())))
        if not done.wait(120):
            raise RuntimeError(f"{mode}: not all {count} messages arrived")
        rate = count / (time.perf_counter() - t0)
        sub.undeclare()
        pub.undeclare()
        return rate
    finally:
        ch.close()


def _round_trips(session, mode: str, endpoint: str, pings: int, hz: float | None) -> list[float]:
    ch = _Child(session, mode, endpoint, 0)
    try:
        got = threading.Event()
        sub = session.declare_subscriber(REPLY, lambda s: got.set())
        values = np.zeros(16)
        pad = mode == "pad-echo"
        pub = Publisher(session, KEY, S.Tick, "bench") if pad else raw_publisher(session, KEY)
        time.sleep(0.3)
        rtts = []
        for i in range(pings + 20):
            got.clear()
            t0 = time.perf_counter()
            if pad:
                pub.put(S.Tick(n=i, values=values))
            else:
                pub.put(msgpack.packb(_raw_msg(i, values.tobytes())))
            if not got.wait(5):
                raise RuntimeError(f"{mode}: no reply to ping {i}")
            if i >= 20:  # warm-up
                rtts.append((time.perf_counter() - t0) * 1e3)
            if hz:
                time.sleep(max(0.0, 1.0 / hz - (time.perf_counter() - t0)))
        sub.undeclare()
        pub.undeclare()
        return rtts
    finally:
        ch.close()


def _pct(xs: list[float], q: float) -> float:
    return float(np.percentile(xs, q))


def main(args) -> int:
    from rich.table import Table

    port = 17600 + os.getpid() % 300
    endpoint = f"tcp/127.0.0.1:{port}"
    session = open_session(BusConfig.for_router(listen=(endpoint,)))
    repeats = getattr(args, "repeats", 5)
    from pad.cli import _console
    console = _console()
    res: dict = {"count": args.count, "pings": args.pings, "repeats": repeats,
                 "cores": os.cpu_count(), "message_bytes": len(S.encode(
                     S.Tick(n=0, values=np.zeros(16)), src="bench", seq=0, t_src=0, t_pub=0))}
    try:
        thr = {"raw": [], "pad_bus": [], "pad_actor": []}
        for r in range(repeats):
            console.print(f"throughput, round {r + 1}/{repeats} ...")
            thr["raw"].append(_throughput(session, "raw-sink", endpoint, args.count, False))
            thr["pad_bus"].append(_throughput(session, "pad-sink", endpoint, args.count, True))
            thr["pad_actor"].append(_throughput(session, "actor-sink", endpoint, args.count, True))
        for k, v in thr.items():
            res[f"throughput_{k}_msg_s"] = round(statistics.median(v))
        # ratios paired round by round (raw and PAD ran back to back), so drift in the machine's
        # load between rounds cancels; the spread says how much to trust them
        for k in ("pad_bus", "pad_actor"):
            ratios = [p / r for p, r in zip(thr[k], thr["raw"])]
            res[f"ratio_throughput_{k.split('_')[1]}_rounds"] = [round(x, 3) for x in ratios]
        paced = max(50, args.pings // 10)
        console.print(f"round trips: {args.pings} back to back, {paced} at 20 Hz ...")
        lat = {}
        for label, mode in (("raw", "raw-echo"), ("pad", "pad-echo")):
            lat[label] = {"b2b": _round_trips(session, mode, endpoint, args.pings, None),
                          "paced": _round_trips(session, mode, endpoint, paced, 20.0)}
        for label in lat:
            for kind in ("b2b", "paced"):
                res[f"rtt_{label}_{kind}_p50_ms"] = round(_pct(lat[label][kind], 50), 4)
                res[f"rtt_{label}_{kind}_p99_ms"] = round(_pct(lat[label][kind], 99), 4)
    finally:
        session.close()
    for k in ("bus", "actor"):
        res[f"ratio_throughput_{k}"] = round(statistics.median(res[f"ratio_throughput_{k}_rounds"]), 3)
    for kind in ("b2b", "paced"):
        res[f"ratio_rtt_{kind}_p50"] = round(res[f"rtt_pad_{kind}_p50_ms"] / res[f"rtt_raw_{kind}_p50_ms"], 3)

    t = Table(title=f"pad bench bus: {res['message_bytes']} B messages, 2 processes on loopback")
    for col in ("figure", "raw zenoh+msgpack", "PAD", "PAD / raw"):
        t.add_column(col, justify="left" if col == "figure" else "right")
    def spread(k):
        r = res[f"ratio_throughput_{k}_rounds"]
        return f"{res[f'ratio_throughput_{k}']:.2f} ({min(r):.2f}–{max(r):.2f})"

    t.add_row("throughput, bus layer (msg/s)", f"{res['throughput_raw_msg_s']:,}",
              f"{res['throughput_pad_bus_msg_s']:,}", spread("bus"))
    t.add_row("throughput, into an actor (msg/s)", f"{res['throughput_raw_msg_s']:,}",
              f"{res['throughput_pad_actor_msg_s']:,}", spread("actor"))
    for kind, name in (("b2b", "back to back"), ("paced", "at 20 Hz")):
        t.add_row(f"round trip p50 {name} (ms)", f"{res[f'rtt_raw_{kind}_p50_ms']:.3f}",
                  f"{res[f'rtt_pad_{kind}_p50_ms']:.3f}", f"{res[f'ratio_rtt_{kind}_p50']:.2f}")
        t.add_row(f"round trip p99 {name} (ms)", f"{res[f'rtt_raw_{kind}_p99_ms']:.3f}",
                  f"{res[f'rtt_pad_{kind}_p99_ms']:.3f}", "")
    console.print(t)
    if args.json:
        print(json.dumps({**res, "environment": environment()}, sort_keys=True))
    return 0


if __name__ == "__main__":
    if len(sys.argv) >= 2 and sys.argv[1] == "--child":
        child(sys.argv[2], sys.argv[3], int(sys.argv[4]))
    else:
        raise SystemExit("use `pad bench bus`")
