"""``pad bench load``: how many demonstrations one machine recognizes and records in real time.

For N = 1 … ``--max``, N copies of ``pad demo`` (real time, seeds 0 … N−1) run at once, each its
own graph — its own router and endpoint, so its own key space; nothing is shared but the CPU. From
each recording, the latency of each stage: the wall time from a sensor message's publication to
the publication of the result for the same sensor time (Kinect frame → low-level likelihoods,
scene cloud → object detections), and the recorder's lag (arrival − publication of everything),
over the second half of each demonstration up to its last scene (steady state: the start has
the Lazy Susan templates to learn and the scenes held meanwhile, and the frames after the last
scene wait for the end of the stream; the whole run's figures are in the JSON). The
action recognizer waits for the object detections of a frame's time (the sensor-time merge), so
its latency includes the object recognizer's.
The baseline is N = 1 in the same run: each figure also comes as a ratio to it.

N demonstrations are *sustained* when every one of them compiles its six steps and every stage
keeps up: the object recognizer's 95th-percentile latency under two of its scan periods (4 s),
and the low-level recognition's under that plus one scan period (5 s) — a frame waits for the
scan at or after its time, up to one period (1 s of sensor time) until it is taken, then for
that scan's recognition, so the action stage cannot be faster than the object stage plus a
period (its earlier limit, 1 s, no recognizer that waits for the objects could meet). A stage
that cannot keep up falls further behind all through the demonstration. The bottleneck is the first stage, upstream first, over
its limit with one demonstration.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from pad.provenance import environment, usable_cpus

#: stage → (the sensor key, the result key)
STAGES = {"actions (Kinect frame → pad/recog/low)": ("pad/sensor/skeleton", "pad/recog/low"),
          "objects (scene cloud → pad/recog/objects)": ("pad/sensor/cloud", "pad/recog/objects")}
_OBJECTS = "objects (scene cloud → pad/recog/objects)"
SCAN_PERIOD_S = 1.0   # [s] the demo's scene clouds (rgbd_rate_hz = 1)
LIMIT_S = {"objects (scene cloud → pad/recog/objects)": 4.0,
           "actions (Kinect frame → pad/recog/low)": 4.0 + SCAN_PERIOD_S}
BASE_PORT = 7520


def stage_latencies(rows, steady: bool = False) -> dict[str, np.ndarray]:
    """[s] each stage's latency per result, and the recorder's lag, from one recording's rows
    (pure: :class:`pad.recording.RawRow`-like objects with key, t_src, t_pub, recv_ns). With
    ``steady``, only the second half of the demonstration (by sensor time): the start has the
    Lazy Susan templates to learn and a backlog of scenes held meanwhile. The frames after the
    last scene are left out there too: no scene covers them, so the sensor-time merge holds them
    until the graph declares the sources finished (the end of the stream, after its drain), at
    whatever load."""
    out = {}
    scenes = [r.t_src for r in rows if r.key == STAGES[_OBJECTS][0]]
    for stage, (src, dst) in STAGES.items():
        sent = {}
        for r in rows:
            if r.key == src:
                sent.setdefault(r.t_src, r.t_pub)
        late = [r for r in rows if r.key == dst and r.t_src in sent]
        if steady and late:
            mid = (min(r.t_src for r in late) + max(r.t_src for r in late)) / 2
            last = max(scenes) if scenes and stage != _OBJECTS else float("inf")
            late = [r for r in late if mid <= r.t_src <= last]
        out[stage] = np.array([(r.t_pub - sent[r.t_src]) / 1e9 for r in late])
    recorded = [r for r in rows if r.t_pub > 0]
    if steady and recorded:
        mid = (recorded[0].recv_ns + recorded[-1].recv_ns) / 2
        recorded = [r for r in recorded if r.recv_ns >= mid]
    out["recorder (publication → recorded)"] = np.array(
        [(r.recv_ns - r.t_pub) / 1e9 for r in recorded])
    return out


def bottleneck(worst_p95: dict[str, float]) -> str | None:
    """The first stage, upstream first, over its limit: the action recognizer waits for the
    object detections of a frame's time, so an object recognizer that falls behind makes both
    late, and it is the one to name. None when every stage keeps up."""
    for stage in ("objects (scene cloud → pad/recog/objects)",
                  "actions (Kinect frame → pad/recog/low)"):
        if worst_p95.get(stage, 0.0) >= LIMIT_S[stage]:
            return stage
    return None


def _stats(x: np.ndarray) -> dict:
    if not len(x):
        return {"n": 0}
    return {"n": int(len(x)), "median_s": round(float(np.median(x)), 3),
            "p95_s": round(float(np.percentile(x, 95)), 3), "max_s": round(float(x.max()), 3)}


def run_level(n: int, out: Path, model: str) -> dict:
    """N demos at once; → per demo: exit code, steps right, and the stage statistics."""
    from pad.recording import read_raw

    procs = []
    for i in range(n):
        folder = out / f"n{n}" / f"demo{i}"
        env = dict(os.environ, PAD_ENDPOINT=f"tcp/127.0.0.1:{BASE_PORT + i}")
        procs.append((folder, subprocess.Popen(
            [sys.executable, "-m", "pad.cli", "demo", "--seed", str(i), "--out", str(folder),
             "--model", model, "--json"], env=env, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True)))
    t0 = time.monotonic()
    demos = []
    try:
        outputs = [p.communicate(timeout=1800) for _, p in procs]
    except BaseException:            # stopped (SIGTERM, Ctrl-C) or timed out: no demo left over
        for _, p in procs:
            p.kill()
        raise
    for (folder, p), (stdout, stderr) in zip(procs, outputs):
        if n == 1 and p.returncode != 0:   # the baseline itself: nothing to compare against
            last = (stderr.strip().splitlines() or ["(no output)"])[-1]
            raise RuntimeError(f"the one-demonstration run failed (exit {p.returncode}): {last}")
        try:
            res = json.loads(stdout.strip().splitlines()[-1])
        except (ValueError, IndexError):
            res = {}
        rows = read_raw(folder / "recording.rrd") if (folder / "recording.rrd").is_file() else []
        demos.append({"exit": p.returncode, "steps_right": res.get("steps_right"),
                      "steps": res.get("steps"), "wall_s": res.get("wall_s"),
                      "cpu_s": res.get("cpu_s"), "actor_cpu_s": res.get("actor_cpu_s") or {},
                      "stages": {k: _stats(v) for k, v in stage_latencies(rows, True).items()},
                      "stages_whole_run": {k: _stats(v)
                                           for k, v in stage_latencies(rows).items()}})
    wall = time.monotonic() - t0
    worst = {}
    for d in demos:
        for k, s in d["stages"].items():
            if s.get("n"):
                worst[k] = max(worst.get(k, 0.0), s["p95_s"])
    sustained = (all(d["exit"] == 0 and d["steps"] == 6 for d in demos)
                 and all(worst.get(k, np.inf) < lim for k, lim in LIMIT_S.items()))
    cpu = sum(d["cpu_s"] or 0.0 for d in demos)
    return {"n": n, "wall_s": round(wall, 1), "demos": demos, "worst_p95_s": worst,
            "sustained": bool(sustained), "cpu_s": round(cpu, 1),
            # the graphs' CPU over the level's wall time × cores: near 1, the machine is saturated
            "machine_busy": round(cpu / (wall * usable_cpus()), 3),
            "busiest_actor": busiest_actor(demos)}


def busiest_actor(demos: list[dict]) -> tuple[str, float] | None:
    """(name, CPU s summed over the demos) of the actor that used the most CPU."""
    by: dict[str, float] = {}
    for d in demos:
        for name, c in d["actor_cpu_s"].items():
            by[name] = by.get(name, 0.0) + (c or 0.0)
    name = max(by, key=by.get, default=None)
    return None if name is None else (name, round(by[name], 1))


def main(args) -> int:
    from pad.cli import (UserError, _console, _demo_failed, _stop_children_on_sigterm,
                         check_out_folder, run_with_status)
    from pad.demo import DEFAULT_MODEL
    from rich.table import Table

    if args.max < 1:
        raise UserError("--max must be ≥ 1")
    out, model = Path(args.out), str(Path(DEFAULT_MODEL).resolve())
    check_out_folder(args.out)
    _stop_children_on_sigterm()
    if not (Path(model) / "model.json").is_file():
        from pad.evals.cli import OBJECT_CONFUSION
        from pad.training import train_pad_model

        run_with_status("pad train", lambda progress: train_pad_model(
            model, str(OBJECT_CONFUSION), progress=progress))
    levels = []
    for n in range(1, args.max + 1):
        try:
            levels.append(run_with_status(f"pad bench load: {n} demonstration(s) at once",
                                          lambda progress, n=n: run_level(n, out, model)))
        except RuntimeError as e:      # not the user's mistake: one line, exit 1 (as pad chaos)
            return _demo_failed(e)
    base = levels[0]["worst_p95_s"]
    for lv in levels:
        lv["ratio_to_one"] = {k: round(v / base[k], 2) if base.get(k) else None
                              for k, v in lv["worst_p95_s"].items()}
    res = {"benchmark": "load", "max": args.max, "levels": levels,
           "sustained": max([lv["n"] for lv in levels if lv["sustained"]], default=0),
           "bottleneck": bottleneck(levels[0]["worst_p95_s"]), "cpus": os.cpu_count()}
    t = Table(title=f"parallel demonstrations in real time on {usable_cpus()} CPUs (worst "
                    "95th-percentile latency, second half of each; × the one-demonstration run)")
    t.add_column("demonstrations")
    for k in base:
        t.add_column(k)
    t.add_column("steps right")
    t.add_column("CPU s: graphs, machine busy, busiest actor")
    t.add_column("sustained?")
    for lv in levels:
        t.add_row(str(lv["n"]), *(f"{lv['worst_p95_s'].get(k, float('nan')):.2f} s "
                                  f"(×{lv['ratio_to_one'].get(k) or float('nan'):.1f})"
                                  for k in base),
                  ", ".join(f"{d['steps_right']}/{d['steps']}" for d in lv["demos"]),
                  f"{lv['cpu_s']:.0f}, {lv['machine_busy']:.0%}"
                  + (", {} {:.0f}".format(*lv["busiest_actor"]) if lv["busiest_actor"] else ""),
                  "yes" if lv["sustained"] else "no")
    c = _console()
    c.print(t)
    c.print(f"sustained in real time: {res['sustained']} demonstration(s); the stage that "
            f"falls behind first, with one: {res['bottleneck'] or 'none'}")
    if args.json:
        print(json.dumps({**res, "environment": environment()}))
    return 0
