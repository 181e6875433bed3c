"""``pad chaos flood``: malformed messages across every key a graph's actors read, while the graph
runs (issue 8's flood scenario, on the table-lifting graph: lockstep, so its result is exactly
reproducible and any effect of the flood on it shows).

The graph runs twice with the same seed — clean, then with a flooder publishing ``count`` hostile
payloads, round robin over the keys the actors subscribe: random bytes, a message of another
schema, a message whose array claims far more data than it carries, a 1 MB array of the wrong
shape (one cycle in a hundred; random bytes otherwise), a map nested 50,000 deep, a message cut
short. Passed when no actor died or
restarted, every hostile payload was rejected and counted by every actor that reads its key
(``pad/error/<actor>``, the launcher's summary), and the run's figures equal the clean run's.
"""
from __future__ import annotations

import asyncio
import functools
import threading
import time
from pathlib import Path

import numpy as np

from pad import schemas as S
from pad.bus import keys

KINDS = ("random bytes", "wrong schema", "array claims more than it carries", "1 MB wrong shape",
         "nested 50,000 deep", "cut short")
#: the figures of the table-lifting report that must not change
COMPARED = ("calibration_rms_mm", "size_bias_error_mm", "reach_error_mm", "policy_moves_m",
            "trials", "visits_per_state", "lift_tilt_rms_mm", "lift_tilt_worst_mm",
            "lift_frames_held")


def hostile_payloads(rng: np.random.Generator, key: str, schema: type):
    """An endless cycle of invalid payloads for ``key`` (whose schema is ``schema``)."""
    tick = S.encode(S.Tick(n=1, values=np.zeros(16)), src="chaos", seq=0, t_src=1, t_pub=1)
    import msgpack

    head = {"schema": schema.SCHEMA, "v": schema.VERSION, "src": "chaos", "seq": 0,
            "t_src": 1, "t_pub": 1}
    claim = msgpack.packb({**head, "pos": {"dtype": "<f8", "shape": [100_000_000, 3],
                                           "data": b"\0" * 8}})
    big = msgpack.packb({**head, "pos": {"dtype": "<f8", "shape": [7],
                                         "data": b"\0" * 1_000_000}})
    deep = b"\x81\xa6schema" + b"\x91" * 50_000 + b"\xc0"
    cycle = 0
    while True:
        yield bytes(rng.integers(0, 256, int(rng.integers(1, 200)), dtype=np.uint8))
        yield tick if schema is not S.Tick else tick[:-3]
        yield claim
        yield big if cycle % 100 == 0 else bytes(rng.integers(0, 256, 64, dtype=np.uint8))
        yield deep
        yield claim[: len(claim) // 2]
        cycle += 1


def flood_targets(subs: dict[str, list[str]]) -> dict[str, type]:
    """Every data key some actor subscribes (from :func:`subscriptions`) → its schema."""
    return {k: keys.SCHEMA_OF[k] for k in sorted({k for ks in subs.values() for k in ks})
            if k in keys.SCHEMA_OF}


def expected_rejections(subs: dict[str, list[str]], sent: dict[str, int]) -> dict[str, int]:
    """Actor → how many of the hostile payloads ``sent`` (per key) it reads, so must reject."""
    return {name: sum(n for k, n in sent.items() if any(keys.glob_match(k, e) for e in exprs))
            for name, exprs in subs.items()}


def subscriptions(graph) -> dict[str, list[str]]:
    """Actor name → the key expressions it subscribes (decoded, not raw), from a dry run of
    each actor's ``run`` on a test double that is never started."""
    from pad import actors
    from pad.testing import FakeNode

    class _Unstarted(FakeNode):
        async def started(self) -> bool:
            return False

    out = {}
    for spec in graph.actors:
        if spec.kind == "recorder":   # reads everything raw: keeps, never rejects
            out[spec.name] = []
            continue
        node = _Unstarted([])
        a = actors.load(spec.kind)
        try:
            asyncio.run(a.run(node, actors.make_config(spec.kind, dict(spec.params))))
        except (ValueError, OSError):
            pass
        out[spec.name] = [k for k, _schemas, raw in node._subs if not raw]
    return out


class Flooder(threading.Thread):
    """Publishes ``count`` hostile payloads round robin over ``targets`` once the graph is
    started; ``sent`` counts them per key."""

    def __init__(self, endpoint: str, targets: dict[str, type], count: int, seed: int,
                 over_s: float = 0.0):
        super().__init__(daemon=True)
        self.endpoint, self.targets, self.count, self.seed = endpoint, targets, count, seed
        self.over_s = over_s   # spread the flood over this long (0: as fast as it goes)
        self.sent = {k: 0 for k in targets}
        self.done = threading.Event()
        self.error: str | None = None
        self.took_s = 0.0

    def run(self) -> None:
        from pad.bus import BusConfig, open_session, raw_publisher

        try:
            session = open_session(BusConfig.for_actor(connect=(self.endpoint,)))
            started = threading.Event()
            tok = session.liveliness().declare_subscriber(keys.STARTED,
                                                          lambda s: started.set(), history=True)
            if not started.wait(120):
                self.error = "the graph never started"
                return
            rng = np.random.default_rng([self.seed, 8])
            pubs = {k: raw_publisher(session, k) for k in self.targets}
            gens = {k: hostile_payloads(rng, k, s) for k, s in self.targets.items()}
            order = list(self.targets)
            t0 = time.monotonic()
            for i in range(self.count):
                if self.over_s and i % 100 == 0:
                    time.sleep(max(0.0, t0 + i * self.over_s / self.count - time.monotonic()))
                k = order[i % len(order)]
                pubs[k].put(next(gens[k]))
                self.sent[k] += 1
            self.took_s = time.monotonic() - t0
            time.sleep(0.5)
            tok.undeclare()
            session.close()
        except Exception as e:   # reported, not raised: the thread has no caller
            self.error = f"{type(e).__name__}: {e}"
        finally:
            self.done.set()


def flood(count: int, seed: int, out: Path, progress=None, realtime: bool = True,
          over_s: float = 50.0) -> dict:
    """Run the table-lifting graph clean and flooded (``realtime``: the scene at 10 fps, 78 s, the
    flood spread over its first ``over_s`` seconds so that every actor is still reading; else as
    fast as both go); → figures and the verdict."""
    from pad.cli import run_graph
    from pad.demo import _with_params, bundled_graph
    from pad.demo_lift import lift_report
    from pad.recording import read_raw

    say = progress or (lambda text: None)

    def graph(folder: Path):
        return _with_params(bundled_graph("table-lift"), recorder={"out": str(folder / "r.rrd")},
                            lift_scene={"seed": seed, "realtime": realtime},
                            mocap={"seed": seed},
                            lift_learner={"seed": seed})

    say("the clean run")
    clean_summary = run_graph(graph(out / "clean"))
    clean = lift_report(read_raw(out / "clean" / "r.rrd"))
    g = graph(out / "flooded")
    subs = subscriptions(g)
    targets = flood_targets(subs)
    from pad.launcher import default_endpoint, failed_actors

    endpoint = g.endpoint or default_endpoint()
    flooder = Flooder(endpoint, targets, count, seed, over_s if realtime else 0.0)
    say(f"the flooded run: {count} hostile payloads over {len(targets)} keys")
    flooder.start()
    summary = run_graph(g)
    flooder.done.wait(60)
    flooded = lift_report(read_raw(out / "flooded" / "r.rrd"))
    expected = expected_rejections(subs, flooder.sent)
    actors = summary["actors"]
    rejected = {name: int(actors[name]["rejected"] or 0) for name in subs}
    clean_rej = {name: int(clean_summary["actors"][name]["rejected"] or 0) for name in subs}
    same = {k: clean.get(k) == flooded.get(k) for k in COMPARED}

    def recorded(folder):
        return sum(1 for r in read_raw(folder / "r.rrd") if r.key in targets)

    res_recorded = recorded(out / "flooded") - recorded(out / "clean")
    res = {"count": count, "sent_per_key": flooder.sent, "kinds": list(KINDS),
           "flood_s": round(flooder.took_s, 2), "flooder_error": flooder.error,
           "rejected": rejected, "expected_rejections": expected,
           "every_rejection_counted": all(rejected[n] - clean_rej[n] == expected[n]
                                          for n in subs),
           "restarts": sum(a["restarts"] for a in actors.values()),
           "died": failed_actors(summary),
           "figures_unchanged": all(same.values()), "changed": [k for k, v in same.items()
                                                                if not v],
           "clean": {k: clean.get(k) for k in COMPARED},
           "wall_s": {"clean": clean_summary.get("wall_s"), "flooded": summary.get("wall_s")}}
    res["recorder_kept"] = res_recorded          # every hostile payload is in the .rrd, raw
    res["ok"] = (flooder.error is None and res["every_rejection_counted"] and not res["died"]
                 and res["restarts"] == 0 and res["figures_unchanged"]
                 and res_recorded == sum(flooder.sent.values()))
    return res


# --- the demo under faults -----------------------------------------------------------------------

def demo_json(folder: Path, *extra: str, seed: int) -> dict:
    """``pad demo --speed max --json`` in a process of its own; → its JSON summary (its log is
    kept as ``demo.log`` in ``folder``: the actors' warnings say what they recovered)."""
    import json
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "pad.cli", "demo", "--speed", "max", "--seed", str(seed),
           "--out", str(folder), "--json", *extra]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "demo.log").write_text(r.stderr)
    try:
        return json.loads(r.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        raise RuntimeError(f"pad demo {' '.join(extra)} failed (exit {r.returncode}): "
                           f"{r.stderr.strip()[-500:]}") from None


def flood_demo(count: int, seed: int, out: Path, over_s: float = 30.0, progress=None) -> dict:
    """``pad chaos flood --graph demo``: ``pad demo --speed max`` clean, then again with
    ``count`` hostile payloads spread over its first ``over_s`` seconds, round robin over every
    key the demo's actors read. Passed when nothing died or restarted, every payload was
    rejected and counted by every actor that reads its key, and the script file and the robot's
    execution are the clean run's."""
    from pad.demo import bundled_graph
    from pad.launcher import default_endpoint

    say = progress or (lambda text: None)
    say("the clean demo")
    clean = demo_json(out / "clean", seed=seed)
    subs = subscriptions(bundled_graph("pad-demo"))
    targets = flood_targets(subs)
    flooder = Flooder(default_endpoint(), targets, count, seed, over_s)
    say(f"the flooded demo: {count} hostile payloads over {len(targets)} keys")
    flooder.start()
    flooded = demo_json(out / "flooded", seed=seed)
    flooder.done.wait(60)
    expected = expected_rejections(subs, flooder.sent)
    rejected = {n: int(flooded["rejected_by"].get(n) or 0) - int(clean["rejected_by"].get(n) or 0)
                for n in subs}
    same = (Path(flooded["script"]).read_bytes() == Path(clean["script"]).read_bytes())
    res = {"count": count, "graph": "pad-demo", "sent_per_key": flooder.sent,
           "kinds": list(KINDS), "flood_s": round(flooder.took_s, 2),
           "flooder_error": flooder.error, "rejected": rejected,
           "expected_rejections": expected,
           "every_rejection_counted": all(rejected[n] == expected[n] for n in subs),
           "restarts": flooded["restarts"], "died": flooded["died"], "same_script": same,
           # the longest Zenoh's thread waited on a full inbox, per actor (a link lapses at 10 s)
           "zenoh_blocked_s": {n: s for n, s in flooded.get("blocked_s", {}).items() if s},
           "steps_right": {"clean": clean["steps_right"], "flooded": flooded["steps_right"]},
           "executed": {"clean": clean["executed"]["done"],
                        "flooded": flooded["executed"]["done"]},
           "wall_s": {"clean": clean["wall_s"], "flooded": flooded["wall_s"]}}
    res["ok"] = (flooder.error is None and res["every_rejection_counted"] and not res["died"]
                 and res["restarts"] == 0 and same
                 and res["executed"]["flooded"] == res["executed"]["clean"])
    return res


# --- sensor faults -------------------------------------------------------------------------------

SENSOR_FAULTS = "drop=0.2,nan=0.02,dup=0.02,swap=0.02"


def sensor_faults(seed: int, out: Path, faults: str = SENSOR_FAULTS, silence: str = "glove=25",
                  progress=None) -> dict:
    """``pad chaos sensors``: the demo as fast as possible, clean and then with ``faults`` on the
    Kinect, glove, force and marker streams and ``silence`` (one sensor going silent), each a
    ``pad demo --json`` of its own; → both runs' figures and the verdict: nothing died or
    restarted, the bad frames were rejected and counted, the silent sensor was reported on
    ``pad/degraded/<actor>``, and a script still came out (how many steps stay right is the
    measure of how gracefully recognition degrades)."""
    say = progress or (lambda text: None)
    demo = functools.partial(demo_json, seed=seed)
    say("the clean demo")
    clean = demo(out / "clean")
    say(f"the demo with sensor faults {faults}, {silence.replace('=', ' silent after ')} s")
    faulty = demo(out / "faulty", "--faults", faults, "--silence", silence)
    quiet = silence.partition("=")[0]
    keep = ("steps_right", "steps", "state_error_mm", "state_error_deg", "rejected", "restarts",
            "died", "wall_s")
    res = {"faults": faults, "silence": silence, "seed": seed,
           "clean": {k: clean.get(k) for k in keep},
           "faulty": {k: faulty.get(k) for k in keep + ("rejected_by", "degraded")},
           "executed": {"clean": clean["executed"]["done"], "faulty": faulty["executed"]["done"]}}
    res["silence_reported"] = any(d["input"] == quiet and not d["recovered"]
                                  for d in faulty["degraded"])
    res["ok"] = (not faulty["died"] and faulty["restarts"] == 0 and faulty["rejected"] > 0
                 and res["silence_reported"] and faulty["steps"] == clean["steps"]
                 and Path(faulty["script"]).is_file())
    return res


# --- kill -9 each actor --------------------------------------------------------------------------

class Killer:
    """``kill -9`` one actor of a launcher's graph ``at_s`` seconds after the sources' go (a
    daemon thread; the launcher restarts the actor by its policy)."""

    def __init__(self, actor: str, at_s: float):
        self.actor, self.at_s = actor, at_s
        self.result: dict = {"actor": actor, "at_s": at_s, "killed": False,
                             "why": "the graph ended first"}
        self._thread: threading.Thread | None = None

    @classmethod
    def parse(cls, spec: str, actors) -> "Killer":
        """``ACTOR@SECONDS`` → a killer; a clear error for a bad spec or an unknown actor."""
        from pad.errors import UserError

        name, sep, when = spec.partition("@")
        try:
            at_s = float(when)
        except ValueError:
            at_s = -1.0
        if not sep or not 0 <= at_s < float("inf"):   # (NaN fails both)
            raise UserError(f"--kill {spec}: write ACTOR@SECONDS, e.g. registrar@15")
        if name not in actors:
            raise UserError(f"--kill {spec}: no actor {name!r} in the graph (it has "
                            f"{', '.join(actors)})")
        return cls(name, at_s)

    def arm(self, launcher) -> None:
        self._thread = threading.Thread(target=self._run, args=(launcher,), daemon=True,
                                        name=f"kill {self.actor}")
        self._thread.start()

    def _run(self, launcher) -> None:
        import os
        import signal

        while launcher.started_at is None or time.monotonic() < launcher.started_at + self.at_s:
            if launcher._stop.is_set():
                return
            time.sleep(0.02)
        child = launcher.children[self.actor]
        proc = child.proc
        if child.done or proc is None or proc.poll() is not None:
            self.result["why"] = "its work was done before the kill time"
            return
        os.kill(proc.pid, signal.SIGKILL)
        self.result.update(killed=True, why="", pid=proc.pid)

    def report(self, summary: dict) -> dict:
        """The kill and the victim's recovery, from the launcher's summary."""
        r = dict(self.result)
        a = summary["actors"][self.actor]
        r.update(restarts=a["restarts"], restart_s=a["restart_s"], rebuilt_s=a.get("rebuilt_s"),
                 caught_up_s=a.get("caught_up_s"))
        r["text"] = (f"{self.actor} at {self.at_s:g} s (pid {r.get('pid')}); restarted "
                     f"{r['restarts']}×, back in {', '.join(f'{x:.2f}' for x in r['restart_s'])} s,"
                     f" state rebuilt in {r['rebuilt_s']} s, caught up in {r['caught_up_s']} s"
                     if r["killed"] else f"{self.actor} not killed: {r['why']}")
        return r


def kills(seed: int, out: Path, actors: list[str] | None = None, at: float = 0.4,
          progress=None) -> dict:
    """``pad chaos kill``: the demo as fast as possible once clean, then once per actor with
    that actor killed (``kill -9``) at ``at`` × the clean run's perception time after the go;
    each a ``pad demo --json`` of its own. Passed when every killed actor was restarted once,
    nothing else restarted or died, the script file is byte-identical to the clean one and the
    robot's execution (each step's result and state error) the same. A source whose work is
    done by the kill time is killed at a fifth of it instead (and so on, down to 0.1 s)."""
    from pad.demo import bundled_graph

    say = progress or (lambda text: None)
    names = [a.name for a in bundled_graph("pad-demo").actors]
    actors = actors or names
    for a in actors:
        if a not in names:
            from pad.errors import UserError

            raise UserError(f"--actors: no actor {a!r} in the demo graph ({', '.join(names)})")

    demo = functools.partial(demo_json, seed=seed)
    say("the clean demo")
    clean = demo(out / "clean")
    clean_script = Path(clean["script"]).read_bytes()
    at_s = round(at * (clean["perception_s"] or clean["wall_s"]), 1)
    runs = {}
    for i, a in enumerate(actors):
        say(f"kill -9 {a} at {at_s} s ({i + 1}/{len(actors)})")
        r = demo(out / f"kill-{a}", "--kill", f"{a}@{at_s}")
        k = r["killed"]
        early = at_s
        while not k["killed"] and early > 0.2:   # a source done by then (the Lazy Susan views,
            early = round(early / 5, 1)          # the demonstrator at full speed) is killed
            say(f"{a} was done by then: kill -9 at {early} s")   # earlier in its work
            r = demo(out / f"kill-{a}", "--kill", f"{a}@{early}")
            k = r["killed"]
        same = Path(r["script"]).is_file() and Path(r["script"]).read_bytes() == clean_script
        runs[a] = {"killed": k["killed"], "why": k["why"], "at_s": k["at_s"],
                   "restarts": r["restarts"],
                   "restart_s": k["restart_s"], "rebuilt_s": k["rebuilt_s"],
                   "caught_up_s": k["caught_up_s"], "same_script": same,
                   "steps_right": r["steps_right"], "executed": r["executed"]["done"],
                   "same_execution": r["executed"]["steps"] == clean["executed"]["steps"],
                   "died": r["died"], "wall_s": r["wall_s"]}
        runs[a]["ok"] = (same and not r["died"] and k["killed"] and r["restarts"] == 1
                         and runs[a]["same_execution"])
    killed = [a for a, x in runs.items() if x["killed"]]
    back = [s for x in runs.values() for s in x["restart_s"]]
    caught = [x["caught_up_s"] for x in runs.values() if x["caught_up_s"] is not None]
    return {"seed": seed, "kill_at_s": at_s, "clean": {"steps_right": clean["steps_right"],
                                                       "executed": clean["executed"]["done"],
                                                       "wall_s": clean["wall_s"],
                                                       "perception_s": clean["perception_s"]},
            "runs": runs, "killed": killed,
            "not_killed": {a: x["why"] for a, x in runs.items() if not x["killed"]},
            "same_script": sum(x["same_script"] for x in runs.values()),
            "restart_s_max": max(back) if back else None,
            "caught_up_s_max": max(caught) if caught else None,
            "ok": all(x["ok"] for x in runs.values())}
