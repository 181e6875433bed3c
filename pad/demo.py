"""``pad demo``: the main job — runs the whole pipeline that exists today, end to end.

``--pipeline pad`` (default): the simulated human performs the six-step task of Table 5.4, seen by
the Kinect, glove, force, AR-marker and RGB-D actors; the object and action recognizers, the
Lazy Susan scanner, the registrar and the compiler turn that into a skill script; everything is
recorded. The run ends with the compiled script next to the ground truth (action, tool, parts
right? the state's translation and rotation error), and a replay of the recorded sensor streams
onto a fresh subscriber compared byte for byte. The action recognizer's model is trained first
(``pad train``) if ``pad-out/models/pad-actions`` does not exist yet.

``--replay RECORDING``: the replay regression — no simulator; the recording's ``pad/sensor/**``
streams are replayed (``pad/graphs/pad-recompile.toml``) into the same recognizers, registrar and
compiler; the recompiled script is compared with the truth of the recording and, byte for byte,
with the script next to it (same seed → the same script).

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

import numpy as np
from rich.table import Table
from scipy.spatial.transform import Rotation

from pad import schemas as S
from pad.graph import parse_graph
from pad.provenance import usable_cpus


DEFAULT_MODEL = "pad-out/models/pad-actions"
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
    for k, seg in enumerate(segs):
        # the state once the step's effect is in place: at the next step's start (or the end)
        t_after = segs[k + 1].t_start if k + 1 < len(segs) else None
        after = (next((m for t, m in poses if t >= t_after), poses[-1][1]) if t_after is not None
                 else poses[-1][1]) if poses else None
        state, S_true = None, None
        if after is not None and seg.part2 and seg.part2 in after.names:
            i, j = after.names.index(seg.target), after.names.index(seg.part2)
            R_ref = Rotation.from_quat(after.quat[j])
            d = R_ref.inv().apply(after.pos[i] - after.pos[j])
            R_rel = R_ref.inv() * Rotation.from_quat(after.quat[i])
            S_true = np.eye(4)
            S_true[:3, :3], S_true[:3, 3] = R_rel.as_matrix(), d
            state = [round(float(x), 1) for x in (*(d * 1000), *R_rel.as_euler("xyz", degrees=True))]
        out.append({"step": seg.step + 1, "action": seg.action, "tool": seg.tool or "N/A",
                    "p1": seg.target, "p2": seg.part2 or "-", "state": state, "S": S_true,
                    "t_start": seg.t_start, "t_end": seg.t_end,
                    "t": round((seg.t_end - seg.t_start) / 1e9, 2)})
    return out


def compare(truth: list[dict], script) -> list[dict]:
    """Each true step against the compiled step that overlaps it most in time: action, tool and
    parts right?, translation error [mm], rotation error [deg] (about the observable axis only
    when the script marks the part's rotation as ambiguous)."""
    from pad.core.registration import axis_error_deg, rotation_error_deg

    rows = []
    for t in truth:
        best, overlap = None, 0
        for s in script.steps:
            o = min(t["t_end"], s.t_end_ns) - max(t["t_start"], s.t_start_ns)
            if o > overlap:
                best, overlap = s, o
        row = {"step": t["step"], "truth": t, "compiled": best}
        if best is not None:
            row["action_ok"] = best.action == t["action"]
            row["tool_ok"] = (best.tool or "N/A") == t["tool"]
            row["parts_ok"] = best.part1 == t["p1"] and best.part2 == t["p2"]
            if best.T is not None and t["S"] is not None:
                row["dt_mm"] = float(np.linalg.norm(best.T[:3, 3] - t["S"][:3, 3]) * 1000)
                row["dr_deg"] = (axis_error_deg(best.T, t["S"], [0, 0, 1]) if best.ambiguous
                                 else rotation_error_deg(best.T, t["S"]))
        rows.append(row)
    return rows


FAULTY_SENSORS = ("kinect", "glove", "force", "markers")


def sensor_params(seed: int, faults: str = "", silence: str | None = None) -> dict:
    """The streaming sensors' parameters: ``faults`` (actors.faults) on each of them, and
    ``silence`` = "SENSOR=SECONDS": that one goes silent after so many seconds."""
    from pad.actors.faults import SensorFaults
    from pad.errors import UserError

    out = {n: {"seed": seed, "faults": faults} for n in FAULTY_SENSORS}
    if silence:
        name, _, when = silence.partition("=")
        if name not in out:
            raise UserError(f"--silence {silence}: SENSOR is one of {', '.join(FAULTY_SENSORS)}")
        out[name]["faults"] = ",".join(filter(None, (faults, f"silent_after={when}")))
    for n, p in out.items():
        try:
            SensorFaults.parse(p["faults"])
        except ValueError as e:
            raise UserError(f"--faults/--silence ({n}): {e}") from None
    return out


def training_needed(model: Path, args) -> str:
    """Why ``pad demo`` must train the action recognizer first ('' if it need not): there is no
    trained model in the folder, or the default folder's was made under an older training
    protocol. A model named with ``--model`` is the user's and kept as it is."""
    from pad.training import PROTOCOL, is_current

    if not (model / "model.json").is_file():
        return "no trained model there"
    if args.replay or str(model) != DEFAULT_MODEL:
        return ""
    try:
        meta = json.loads((model / "model.json").read_text()).get("meta", {})
    except ValueError:
        return ""   # RecognizerModel.load reports it
    if is_current(meta):
        return ""
    return (f"trained under protocol {meta.get('protocol', 1)}, this PAD trains under "
            f"{PROTOCOL}")


def check_model(model: Path) -> None:
    """A model folder the actions actor could not load is the user's mistake, named here rather
    than as the actor's failure after the graph has started."""
    from pad.cli import UserError
    from pad.core.recognizer import RecognizerModel

    try:
        RecognizerModel.load(model)
    except (ValueError, OSError) as e:
        raise UserError(f"--model {model}: {e}") from None


def check_replay_source(source: Path) -> list:
    """The recording a replay reads must be readable and hold sensor streams to replay; → its
    rows (read once: the run compares against them)."""
    from pad.cli import UserError
    from pad.recording import RecordingError, read_raw

    try:
        rows = read_raw(source)
    except RecordingError as e:
        raise UserError(f"--replay {e}") from None
    if not any(r.key.startswith("pad/sensor/") for r in rows):
        raise UserError(f"--replay {source}: it holds no pad/sensor/** messages to replay "
                        "(record one with `pad demo`)")
    return rows


def run_demo(args) -> int:
    from pad.cli import UserError, _console, check_out_folder, run_graph
    from pad.launcher import failed_actors
    from pad.core.anthropometry import subject_set
    from pad.recording import read_raw, valid_rows

    console = _console()
    if args.task and args.pipeline and args.task != args.pipeline:
        raise UserError(f"pad demo {args.task} --pipeline {args.pipeline}: two pipelines; "
                        "give one")
    pipeline = args.task or args.pipeline or "pad"
    if pipeline != "pad":   # what only the assembly demonstration reads is a mistake elsewhere
        given = [opt for opt, v in (("--replay", args.replay), ("--faults", args.faults),
                                    ("--silence", args.silence), ("--kill", args.kill),
                                    ("--subject", args.subject != "fine:1"),
                                    ("--model", args.model != DEFAULT_MODEL))
                 if v]
        if given:
            raise UserError(f"pad demo {pipeline}: {', '.join(given)} "
                            f"{'applies' if len(given) == 1 else 'apply'} to the pad "
                            "pipeline only")
    if pipeline == "table-lift" and args.out == "pad-out/demo":
        args.out = "pad-out/table-lift"
    check_out_folder(args.out)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rrd = out / "recording.rrd"
    if pipeline == "bus-check":
        return _bus_check(args, console, out)
    if pipeline == "table-lift":
        from pad.demo_lift import run_table_lift

        return run_table_lift(args, console, out)
    try:
        subject_set(args.subject)
    except ValueError as e:
        raise UserError(str(e)) from None
    killer = None
    if getattr(args, "kill", None):   # checked before any training: a typo costs nothing
        from pad.chaos import Killer

        killer = Killer.parse(args.kill, [a.name for a in bundled_graph(
            "pad-recompile" if args.replay else "pad-demo").actors])
    speed = 0.0 if args.speed == "max" else 1.0
    model = Path(args.model)
    if model.exists() and not model.is_dir():
        raise UserError(f"--model {model}: not a folder (a trained model is a folder of files)")
    if args.replay and (args.faults or args.silence):
        raise UserError("--faults/--silence act on the simulated sensors; a --replay has none "
                        "(its sensor streams are the recording's)")
    # every sensor option checked before any training, as --kill is (a replay has no sensors)
    sensors = None if args.replay else sensor_params(args.seed, args.faults, args.silence)
    why = training_needed(model, args)
    if why:
        if args.replay:
            raise UserError(f"--model {model}: no trained model there; the replay must use the "
                            "model the recording was made with")
        from pad.cli import run_with_status
        from pad.evals.cli import OBJECT_CONFUSION
        from pad.training import train_pad_model

        console.print(f"{model}: {why}; training")
        run_with_status("pad train", lambda progress: train_pad_model(
            model, str(OBJECT_CONFUSION), progress=progress))
        console.print(f"trained the action recognizer: {model}")
    check_model(model)
    script_path = out / "script.json"
    seeded = {k: {"seed": args.seed} for k in ("objects", "registrar")}
    replay_rows: list = []
    if args.replay:
        source = Path(args.replay)
        if not source.is_file():
            raise UserError(f"--replay {source}: " + ("a folder, not a recording"
                                                      if source.is_dir() else "no such recording"))
        if source.resolve() == rrd.resolve():
            raise UserError(f"--replay {source}: choose another --out, the replay would "
                            "overwrite the recording it reads")
        replay_rows = check_replay_source(source)
        g = _with_params(bundled_graph("pad-recompile"), recorder={"out": str(rrd)},
                         replay={"file": str(source), "speed": speed}, actions={"model": str(model)},
                         compiler={"out": str(script_path)}, **seeded)
        console.print(f"[bold]pad demo --replay[/]: {source}'s sensor streams into the "
                      "recognizers, registrar and compiler (no simulator)")
    else:
        source = rrd
        g = _with_params(bundled_graph("pad-demo"), recorder={"out": str(rrd)},
                         demonstrator={"seed": args.seed, "subject": args.subject, "speed": speed},
                         **sensors,
                         rgbd={"seed": args.seed}, scanner={"seed": args.seed},
                         actions={"model": str(model)}, compiler={"out": str(script_path)},
                         executor={"seed": args.seed}, **seeded)
        console.print(f"[bold]pad demo[/]: subject {args.subject} performs the six-step task of "
                      f"Table 5.4 ({'as fast as possible' if not speed else 'in real time'})")
    script_path.unlink(missing_ok=True)   # only once every option has been checked
    rrd.unlink(missing_ok=True)           # (an earlier run's must not pass for this one's)
    t0 = time.monotonic()
    summary = run_graph(g, table=console.is_terminal, on_launch=killer and killer.arm)
    wall = time.monotonic() - t0
    stopped = bool(summary.get("stop_requested"))   # Ctrl-C / SIGTERM cut the run short
    if not rrd.is_file():
        if stopped:
            console.print("pad demo: stopped before the recording began; nothing to report")
            return 130
        console.print(f"[red]pad demo: the recorder wrote no {rrd}[/] (see its log above)")
        return 1
    killed = killer.report(summary) if killer else None
    if killed:
        console.print(f"[yellow]kill -9[/]: {killed['text']}")
    rows = valid_rows(read_raw(rrd))   # (a flood's hostile payloads are in the file, raw)
    counts = {}
    for r in rows:
        counts[r.key] = counts.get(r.key, 0) + 1
    source_rows = rows if source == rrd else replay_rows
    steps = truth_steps(source_rows)
    from pad.core.script import SkillScript, read as read_script

    script = read_script(script_path) if script_path.is_file() else SkillScript([])
    cmp = compare(steps, script)
    if args.replay:
        sent = sum(1 for r in source_rows if r.key.startswith("pad/sensor/"))
        got = sum(v for k, v in counts.items() if k.startswith("pad/sensor/"))
        identical, replay_s = got == sent, 0.0
        original = source.parent / "script.json"
        same_script = None if stopped else (   # (a run cut short is not compared)
            original.is_file() and script_path.is_file()
            and original.read_bytes() == script_path.read_bytes())
    elif stopped:   # (a run cut short is not checked: its report is what it got to)
        sent = got = sum(v for k, v in counts.items() if k.startswith("pad/sensor/"))
        identical, replay_s, same_script = None, 0.0, None
    else:
        sent, got, identical, replay_s = replay_check(rows, "pad/sensor/**")
        same_script = None

    t = Table(title="the skill script Σ (Eq. 5.19), compiled from the demonstration, against "
                    "the ground truth")
    for col in ("step", "action A", "tool T", "P1", "P2", "state S: Dx Dy Dz (mm), ψ θ φ (°)",
                "right?", "ΔS"):
        t.add_column(col)
    for row in cmp:
        tr, c = row["truth"], row["compiled"]
        st = "—" if tr["state"] is None else "  ".join(f"{x:g}" for x in tr["state"])
        t.add_row(str(tr["step"]), tr["action"], tr["tool"], tr["p1"], tr["p2"], st,
                  "[dim]truth[/]", "")
        if c is None:
            t.add_row("", "[red]not recognized[/]", "", "", "", "", "[red]no[/]", "")
            continue
        cs = "failed: " + c.reason if c.T is None else "  ".join(
            f"{v:.1f}" for v in _state_list(c.T))
        right = all(row.get(k) for k in ("action_ok", "tool_ok", "parts_ok"))
        ds = (f"{row['dt_mm']:.1f} mm, {row['dr_deg']:.1f}°" if "dt_mm" in row else "—")
        t.add_row("", c.action, c.tool or "N/A", c.part1, c.part2, cs,
                  "[green]yes[/]" if right else "[red]no[/]", ds, end_section=True)
    console.print(t)
    demo_s = sum(1 for r in source_rows if r.key == "pad/truth/body") / 100.0
    perception_s = perception_time_s(rows, replayed=bool(args.replay))
    t2 = Table(title="streams")
    for col in ("key", "messages", "rate on the sensor clock"):
        t2.add_column(col)
    for key in SENSOR_KEYS + ("pad/recog/objects", "pad/recog/low", "pad/recog/step",
                              "pad/recog/state", "pad/script/step", "pad/robot/progress"):
        t2.add_row(key, str(counts.get(key, 0)),
                   f"{counts.get(key, 0) / demo_s:.1f} Hz" if demo_s else "-")
    console.print(t2)
    from pad.execute_cmd import execution_report, print_report

    execution = execution_report(rows)
    if execution:
        print_report(console, execution, "the simulated Baxter executing the script as it was "
                                         "compiled (ch. 6)")
    rejected = sum(a["rejected"] or 0 for a in summary["actors"].values())
    degraded = [S.decode(r.payload)[1] for r in rows if r.key.startswith("pad/degraded/")]
    for d in degraded:
        console.print(f"[yellow]degraded[/]: {d.input}: {d.problem}")
    restarts = sum(a["restarts"] for a in summary["actors"].values())
    n_right = sum(all(r.get(k) for k in ("action_ok", "tool_ok", "parts_ok")) for r in cmp)
    dts = [r["dt_mm"] for r in cmp if "dt_mm" in r]
    drs = [r["dr_deg"] for r in cmp if "dr_deg" in r]
    expected_restarts = 1 if killed and killed["killed"] else 0
    ok = bool(identical and got == sent and len(steps) == 6 and restarts == expected_restarts
          and all(counts.get(k, 0) > 0 for k in SENSOR_KEYS) and script_path.is_file()
          and same_script is not False)
    console.print(f"steps right (action, tool, parts): {n_right}/{len(steps)}; state error "
                  + (f"median {np.median(dts):.1f} mm / {np.median(drs):.2f}°, worst "
                     f"{max(dts):.1f} mm / {max(drs):.2f}°" if dts else "—"))
    if args.replay:
        console.print(f"replayed {sent} sensor messages, {got} recorded back; graph wall time "
                      f"{wall:.1f} s; rejected {rejected}, restarts {restarts}")
        console.print("[yellow]stopped[/] (Ctrl-C / SIGTERM) before the recompiled script was "
                      "complete: not compared" if stopped else
                      f"recompiled script {'IDENTICAL to' if same_script else 'DIFFERS from'} "
                      f"{source.parent / 'script.json'}")
    elif stopped:
        console.print(f"[yellow]stopped[/] (Ctrl-C / SIGTERM) after {wall:.1f} s of graph wall "
                      f"time: the report covers the {demo_s:.1f} s demonstrated; the replay was "
                      f"not checked; rejected {rejected}, restarts {restarts}")
    else:
        console.print(f"demonstration {demo_s:.1f} s, graph wall time {wall:.1f} s; replay of "
                      f"{sent} sensor messages {'byte-identical' if identical else 'DIFFERENT'} "
                      f"({got} received, {replay_s:.2f} s); rejected {rejected}, restarts "
                      f"{restarts}")
    if perception_s is not None and demo_s:
        console.print(f"perception to script: {perception_s:.1f} s from the first sensor message "
                      f"to the last script step, {perception_s / demo_s:.2f} × the "
                      f"demonstration's {demo_s:.1f} s")
    big = max(summary["actors"].items(), key=lambda kv: kv[1].get("peak_rss_mb", 0))
    console.print(f"graph memory: peak {summary['memory_mb']:.0f} MB (the actors' PSS summed), "
                  f"largest actor {big[0]} {big[1].get('peak_rss_mb', 0):.0f} MB RSS")
    console.print(cpu_line(summary, wall))
    console.print(f"skill script: {script_path}  (`pad script show {script_path}`)")
    console.print(f"recording: {rrd}  (open with `rerun {rrd}`; `pad rrd info {rrd}`)")
    if args.json:
        print(json.dumps({"ok": ok, "steps_right": n_right, "steps": len(steps),
                          "state_error_mm": [round(x, 2) for x in dts],
                          "state_error_deg": [round(x, 2) for x in drs],
                          "demo_s": demo_s, "wall_s": round(wall, 2),
                          "perception_s": perception_s,
                          "perception_ratio": (round(perception_s / demo_s, 3)
                                               if perception_s is not None and demo_s else None),
                          "memory_mb": summary["memory_mb"],
                          "cpu_s": summary["cpu_s"],
                          "launcher_cpu_s": summary["launcher_cpu_s"],
                          "machine_busy": machine_busy(summary["cpu_s"], wall),
                          "actor_cpu_s": {n: a["cpu_s"] for n, a in summary["actors"].items()},
                          "actor_peak_rss_mb": {n: a.get("peak_rss_mb")
                                                for n, a in summary["actors"].items()},
                          "counts": counts, "replay": {"sent": sent, "received": got,
                                                       "identical": identical},
                          "same_script": same_script,
                          "executed": {"done": sum(e["status"] == "done" for e in execution),
                                       "steps": execution},
                          "rejected": rejected, "restarts": restarts, "recording": str(rrd),
                          "rejected_by": {n: a["rejected"] for n, a in summary["actors"].items()},
                          "blocked_s": {n: a["blocked_s"] for n, a in summary["actors"].items()},
                          "died": failed_actors(summary),
                          "degraded": [{"input": d.input, "problem": d.problem,
                                        "recovered": d.recovered} for d in degraded],
                          "killed": killed,
                          "script": str(script_path), "stopped": stopped}))
    return 130 if stopped else 0 if ok else 1


def machine_busy(cpu_s: float, wall_s: float) -> float | None:
    """The share of the machine the graph used: its CPU seconds (the actors' and the
    launcher's) over wall seconds × usable cores (1.0: every core busy all the time, where a
    real-time demonstration falls behind). Other programs' load is not in it."""
    return round(cpu_s / (wall_s * usable_cpus()), 3) if wall_s > 0 else None


def cpu_line(summary: dict, wall_s: float, top: int = 4) -> str:
    """One line: the graph's CPU seconds, the share of the machine, the busiest actors."""
    by = sorted(((a["cpu_s"] or 0.0, n) for n, a in summary["actors"].items()), reverse=True)
    busy = machine_busy(summary["cpu_s"], wall_s)
    return (f"graph CPU: {summary['cpu_s']:.0f} s over {wall_s:.0f} s on {usable_cpus()} cores"
            + (f" ({busy:.0%} of the machine)" if busy is not None else "") + "; busiest: "
            + ", ".join(f"{n} {c:.0f} s" for c, n in by[:top])
            + f"; launcher (its router) {summary['launcher_cpu_s']:.0f} s")


def perception_time_s(rows, replayed: bool = False) -> float | None:
    """[s] From the first sensor (or simulator truth) message to the last compiled script step:
    how long perception took to turn the demonstration into its script. On the publication
    stamps — a restarted recorder stamps what it recovers with the time it recovered it — but
    for a replay (``replayed``) on the recorder's arrival clock: a replay republishes the
    recorded bytes, the first run's stamps included. None if no step was compiled."""
    def at(r):
        return r.recv_ns if replayed else r.t_pub

    steps = [at(r) for r in rows if r.key == "pad/script/step"]
    inputs = [at(r) for r in rows if r.key.startswith(("pad/sensor/", "pad/truth/"))]
    if not steps or not inputs:
        return None
    return round((max(steps) - min(inputs)) / 1e9, 2)


def _state_list(T) -> list[float]:
    from pad.core.script import STATE_KEYS, state_numbers

    n = state_numbers(T)
    return [n[k] for k in STATE_KEYS]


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
