"""``pad demo``: the main job — runs the whole pipeline that exists today, end to end.

Until the simulated demonstrator and the recognizers exist (issues 3-6), that pipeline is the
runtime's own: the ``bus-check`` graph (a source, a relay, a counting witness and the recorder, each
its own process), then a replay of the recording onto a fresh subscriber. It reports what arrived,
what was recorded and whether the replay was byte-identical.
"""
from __future__ import annotations

import dataclasses
import json
import threading
import time
from importlib import resources
from pathlib import Path

from rich.console import Console
from rich.table import Table

from pad.graph import parse_graph


def bundled_graph(name: str, source_name: str | None = None):
    text = resources.files("pad").joinpath("graphs", f"{name}.toml").read_text()
    return parse_graph(text, source_name or f"pad/graphs/{name}.toml")


def run_demo(args) -> int:
    from pad.bus import BusConfig, open_session
    from pad.cli import run_graph
    from pad.recording import read_raw
    from pad.replay import plan, run_replay

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rrd, report = out / "recording.rrd", out / "counter.json"
    rate = 0.0 if args.speed == "max" else 200.0
    g = bundled_graph("bus-check")
    actors = []
    for a in g.actors:
        params = dict(a.params)
        if a.kind == "recorder":
            params["out"] = str(rrd)
        elif a.kind == "counter":
            params["out"] = str(report)
        elif a.kind == "ticker":
            params.update(rate_hz=rate, count=args.frames, seed=args.seed)
        actors.append(dataclasses.replace(a, params=params))
    g = dataclasses.replace(g, actors=tuple(actors))
    from pad.cli import _console
    console = _console()
    console.print(f"[bold]pad demo[/]: graph {g.name}, {args.frames} frames "
                  f"{'as fast as possible' if rate == 0 else f'at {rate:g} Hz'}")
    summary = run_graph(g, table=console.is_terminal)

    counts = json.loads(report.read_text())["streams"] if report.exists() else {}
    rows = read_raw(rrd)
    data_rows = [r for r in rows if r.key.startswith("pad/test/")]

    # replay the recording onto a fresh subscriber and compare bytes
    got: list[tuple[str, bytes]] = []
    lock = threading.Lock()
    session = open_session(BusConfig.for_actor())
    sub = session.declare_subscriber("pad/test/**", lambda s: (lock.acquire(), got.append(
        (str(s.key_expr), s.payload.to_bytes())), lock.release()))
    p = plan(rows, only=("pad/test/**",))
    t0 = time.monotonic()
    router = open_session(BusConfig.for_router())  # the graph's rendezvous is gone: host one
    run_replay(session, p, speed=None)
    deadline = time.monotonic() + 10
    while len(got) < len(p.rows) and time.monotonic() < deadline:
        time.sleep(0.05)
    replay_s = time.monotonic() - t0
    sub.undeclare()
    session.close()
    router.close()
    identical = got == [(r.key, r.payload) for r in p.rows]

    tick = counts.get("pad/test/tick ticker", {})
    echo = counts.get("pad/test/echo relay", {})
    checks = [
        ("frames received by the counter", args.frames, tick.get("received", 0)),
        ("frames relayed and received", args.frames, echo.get("received", 0)),
        ("sequence gaps", 0, tick.get("gaps", 0) + echo.get("gaps", 0)),
        ("data messages in the .rrd", 2 * args.frames, len(data_rows)),
        ("replayed messages received", len(p.rows), len(got)),
        ("replay byte-identical, same order", True, identical),
        ("actor restarts", 0, sum(a["restarts"] for a in summary["actors"].values())),
    ]
    t = Table(title="pad demo: runtime pipeline")
    for col in ("check", "expected", "got", "ok"):
        t.add_column(col)
    ok_all = True
    for name, want, have in checks:
        ok = want == have
        ok_all &= ok
        t.add_row(name, str(want), str(have), "[green]yes[/]" if ok else "[red]NO[/]")
    console.print(t)
    console.print(f"recording: {rrd}  (open with `rerun {rrd}`; `pad rrd info {rrd}`)")
    console.print(f"graph wall time {summary['wall_s']:.2f} s, replay {replay_s:.2f} s")
    if args.json:
        print(json.dumps({"ok": ok_all, "checks": {n: {"expected": w, "got": h} for n, w, h in checks},
                          "recording": str(rrd), "graph_wall_s": summary["wall_s"],
                          "replay_s": round(replay_s, 3)}, default=str))
    return 0 if ok_all else 1
