"""``pad demo``: the main job — runs the whole pipeline that exists today, end to end.

``--pipeline pad`` (default): the simulated human performs the six-step task of Table 5.4, seen by
the Kinect, glove, force, AR-marker and RGB-D actors, everything recorded; then the recorded sensor streams are
replayed onto a fresh subscriber and compared byte for byte (the check that recorded data can
stand in for the simulated sensors). The recognizers, registrar and compiler that turn the
sensor streams into a skill script are issues 4 and 5; until they exist the table shows the
ground truth each compiled step will be checked against.

``--pipeline bus-check``: the runtime's own check (a source, a relay, a counting witness and the
recorder).
"""
from __future__ import annotations

import dataclasses
import json
import threading
import time
from importlib import resources
from pathlib import Path

from rich.table import Table
from scipy.spatial.transform import Rotation

from pad import schemas as S
from pad.graph import parse_graph


SENSOR_KEYS = ("pad/sensor/skeleton", "pad/sensor/glove", "pad/sensor/force", "pad/sensor/markers",
               "pad/sensor/cloud")


def bundled_graph(name: str, source_name: str | None = None):
    text = resources.files("pad").joinpath("graphs", f"{name}.toml").read_text()
    return parse_graph(text, source_name or f"pad/graphs/{name}.toml")


def _with_params(g, **by_kind):
    actors = []
    for a in g.actors:
        params = dict(a.params)
        params.update(by_kind.get(a.kind, {}))
        actors.append(dataclasses.replace(a, params=params))
    return dataclasses.replace(g, actors=tuple(actors))


def replay_check(rows, pattern: str) -> tuple[int, int, bool, float]:
    """Replay the rows matching ``pattern`` onto a fresh subscriber: (sent, got, identical, s)."""
    from pad.bus import BusConfig, open_session
    from pad.replay import plan, run_replay

    got: list[tuple[str, bytes]] = []
    lock = threading.Lock()
    router = open_session(BusConfig.for_router())  # the graph's rendezvous is gone: host one
    session = open_session(BusConfig.for_actor())

    def on_sample(s):
        with lock:
            got.append((str(s.key_expr), s.payload.to_bytes()))

    sub = session.declare_subscriber(pattern, on_sample)
    p = plan(rows, only=(pattern,))
    t0 = time.monotonic()
    run_replay(session, p, speed=None)
    deadline = time.monotonic() + 20
    while len(got) < len(p.rows) and time.monotonic() < deadline:
        time.sleep(0.05)
    took = time.monotonic() - t0
    sub.undeclare()
    session.close()
    router.close()
    return len(p.rows), len(got), got == [(r.key, r.payload) for r in p.rows], took


def truth_steps(rows) -> list[dict]:
    """Each performed step with its true assembly state S (pose of the part in the reference
    part's frame, Eq. 5.10's D_x, D_y, D_z and angles) from the truth keys of a recording."""
    segs, poses = [], []
    for r in rows:
        if r.key == "pad/truth/segment":
            segs.append(S.decode(r.payload)[1])
        elif r.key == "pad/truth/objects":
            hdr, m = S.decode(r.payload)
            poses.append((hdr.t_src, m))
    out = []
    for seg in segs:
        after = next((m for t, m in poses if t >= seg.t_end), poses[-1][1] if poses else None)
        state = None
        if after is not None and seg.part2 and seg.part2 in after.names:
            i, j = after.names.index(seg.target), after.names.index(seg.part2)
            R_ref = Rotation.from_quat(after.quat[j])
            d = R_ref.inv().apply(after.pos[i] - after.pos[j]) * 1000
            rel = (R_ref.inv() * Rotation.from_quat(after.quat[i])).as_euler("xyz", degrees=True)
            state = [round(float(x), 1) for x in (*d, *rel)]
        out.append({"step": seg.step + 1, "action": seg.action, "tool": seg.tool or "N/A",
                    "p1": seg.part2 or "-", "p2": seg.target, "state": state,
                    "t": round((seg.t_end - seg.t_start) / 1e9, 2)})
    return out


def run_demo(args) -> int:
    from pad.cli import UserError, _console, run_graph
    from pad.core.anthropometry import subject_set
    from pad.recording import read_raw

    console = _console()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rrd = out / "recording.rrd"
    if args.pipeline == "bus-check":
        return _bus_check(args, console, out)
    try:
        subject_set(args.subject)
    except ValueError as e:
        raise UserError(str(e)) from None
    speed = 0.0 if args.speed == "max" else 1.0
    g = _with_params(bundled_graph("pad-demo"), recorder={"out": str(rrd)},
                     demonstrator={"seed": args.seed, "subject": args.subject, "speed": speed},
                     kinect={"seed": args.seed}, glove={"seed": args.seed},
                     force={"seed": args.seed}, markers={"seed": args.seed},
                     rgbd={"seed": args.seed})
    console.print(f"[bold]pad demo[/]: subject {args.subject} performs the six-step task of "
                  f"Table 5.4 ({'as fast as possible' if not speed else 'in real time'})")
    t0 = time.monotonic()
    summary = run_graph(g, table=console.is_terminal)
    wall = time.monotonic() - t0
    rows = read_raw(rrd)
    counts = {}
    for r in rows:
        counts[r.key] = counts.get(r.key, 0) + 1
    steps = truth_steps(rows)
    sent, got, identical, replay_s = replay_check(rows, "pad/sensor/**")

    t = Table(title="the demonstration: ground truth of each step (the skill script's Σ_i)")
    for col in ("step", "action A", "tool T", "P1 (reference)", "P2", "state S: Dx Dy Dz (mm), ψ θ φ (°)",
                "compiled"):
        t.add_column(col)
    for s in steps:
        st = "—" if s["state"] is None else "  ".join(f"{x:g}" for x in s["state"])
        t.add_row(str(s["step"]), s["action"], s["tool"], s["p1"], s["p2"], st,
                  "[dim]recognizers: issues 4-5[/]")
    console.print(t)
    demo_s = sum(1 for r in rows if r.key == "pad/truth/body") / 100.0
    t2 = Table(title="sensor streams")
    for col in ("key", "messages", "rate on the sensor clock"):
        t2.add_column(col)
    for key in SENSOR_KEYS:
        t2.add_row(key, str(counts.get(key, 0)),
                   f"{counts.get(key, 0) / demo_s:.1f} Hz" if demo_s else "-")
    console.print(t2)
    rejected = sum(a["rejected"] or 0 for a in summary["actors"].values())
    restarts = sum(a["restarts"] for a in summary["actors"].values())
    ok = (identical and got == sent and len(steps) == 6 and rejected == 0 and restarts == 0
          and all(counts.get(k, 0) > 0 for k in SENSOR_KEYS))
    console.print(f"demonstration {demo_s:.1f} s, graph wall time {wall:.1f} s; replay of "
                  f"{sent} sensor messages {'byte-identical' if identical else 'DIFFERENT'} "
                  f"({got} received, {replay_s:.2f} s); rejected {rejected}, restarts {restarts}")
    console.print(f"recording: {rrd}  (open with `rerun {rrd}`; `pad rrd info {rrd}`)")
    if args.json:
        print(json.dumps({"ok": ok, "steps": steps, "demo_s": demo_s, "wall_s": round(wall, 2),
                          "counts": counts, "replay": {"sent": sent, "received": got,
                                                       "identical": identical},
                          "rejected": rejected, "restarts": restarts, "recording": str(rrd)}))
    return 0 if ok else 1


def _bus_check(args, console, out: Path) -> int:
    from pad.cli import run_graph
    from pad.recording import read_raw

    rrd, report = out / "recording.rrd", out / "counter.json"
    rate = 0.0 if args.speed == "max" else 200.0
    g = _with_params(bundled_graph("bus-check"), recorder={"out": str(rrd)},
                     counter={"out": str(report)},
                     ticker={"rate_hz": rate, "count": args.frames, "seed": args.seed})
    console.print(f"[bold]pad demo --pipeline bus-check[/]: {args.frames} frames "
                  f"{'as fast as possible' if rate == 0 else f'at {rate:g} Hz'}")
    summary = run_graph(g, table=console.is_terminal)
    counts = json.loads(report.read_text())["streams"] if report.exists() else {}
    rows = read_raw(rrd)
    data_rows = [r for r in rows if r.key.startswith("pad/test/")]
    sent, got, identical, replay_s = replay_check(rows, "pad/test/**")
    tick = counts.get("pad/test/tick ticker", {})
    echo = counts.get("pad/test/echo relay", {})
    checks = [
        ("frames received by the counter", args.frames, tick.get("received", 0)),
        ("frames relayed and received", args.frames, echo.get("received", 0)),
        ("sequence gaps", 0, tick.get("gaps", 0) + echo.get("gaps", 0)),
        ("data messages in the .rrd", 2 * args.frames, len(data_rows)),
        ("replayed messages received", sent, got),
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
    console.print(f"recording: {rrd}; graph wall time {summary['wall_s']:.2f} s, replay {replay_s:.2f} s")
    if args.json:
        print(json.dumps({"ok": ok_all, "checks": {n: {"expected": w, "got": h} for n, w, h in checks},
                          "recording": str(rrd), "graph_wall_s": summary["wall_s"],
                          "replay_s": round(replay_s, 3)}, default=str))
    return 0 if ok_all else 1
