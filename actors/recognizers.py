"""The recognizer actors: thin shells over :mod:`pad.core.recognizer` and :mod:`pad.core.objects`.

``actions``: keys in ``pad/sensor/skeleton``, ``pad/sensor/glove``, ``pad/sensor/force``,
``pad/recog/objects``; keys out ``pad/recog/low`` (every window's HMM scores),
``pad/recog/mid`` (the Bayesian posterior with part and tool) and ``pad/recog/step`` (each step
when it has finished, decided by the high-level HMM when the model has one, the Bayesian
model's decision beside it). A bad frame (NaN joints, wrong shape, time going backwards) is rejected
with the reason on ``pad/error/<actor>`` and the actor carries on.

``objects``: keys in ``pad/sensor/templates`` (Lazy Susan views) and ``pad/sensor/cloud`` (scene
clouds; one per ``scan_every_s`` of sensor time is recognized, the rest skipped — a whole search
takes ≈1.6 s a scene on this machine, one helped by the last scan's ``SceneMemory`` ≈0.5–1 s);
key out ``pad/recog/objects``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pad import schemas as S

from .runtime import Node, log


SYNC_STREAMS = ("objects", "glove", "force", "skeleton")
_STREAM_OF = {"pad.SkeletonFrame": "skeleton", "pad.GloveFrame": "glove",
              "pad.ForceFrame": "force", "pad.ObjectDetections": "objects"}


@dataclass(frozen=True)
class ActionsConfig:
    model: str = "pad-out/models/pad-actions"   # folder written by `pad train`
    kinect_pose: str = "sim"    # T_world_kinect: "sim" (the simulated Kinect's) or 16 numbers
    min_on: int = 5             # windows detected in a row to start a step
    min_off: int = 10           # windows not detected in a row to end it
    min_windows: int = 0        # fewest windows a step lasts (shorter: a spurious detection,
    #                             dropped); 0 = the model's HMM window (15)
    reference: str = ""         # the part the assembly is built on (P2): never a step's P1
    high_level: bool = True     # filter the steps through the model's high-level HMM (3.3.4),
    #                             if it has one; off: the steps are the Bayesian model's
    sync: str = "objects,glove,force,skeleton"   # streams merged in sensor time (leave out
    #                             the ones the graph does not have; their order breaks ties)
    max_wait_s: float = 0.0     # [s, wall] a message waits at most this long for the other
    #                             streams; 0 = until they come (deterministic: the end of the
    #                             sources releases the rest). Set it for a live sensor that
    #                             may stall, at the price of a result that depends on timing.
    silent_after_s: float = 15.0  # [s, wall] a sensor stream (skeleton, glove, force) silent
    #                             this long while one past it sends (a dead sensor) is not
    #                             waited for until it sends again, and that is said on
    #                             pad/degraded/<actor>; 0 = always wait. Never the objects stream:
    #                             the object recognizer falls seconds behind under load, and
    #                             not waiting for it would change the script (measured: 0 of 6
    #                             steps right with three demonstrations on two cores)

    def __post_init__(self):
        self.pose()
        self.streams()
        if self.min_windows < 0:
            raise ValueError(f"min_windows must be ≥ 0 windows, got {self.min_windows}")
        if self.silent_after_s < 0:
            raise ValueError(f"silent_after_s must be ≥ 0 s, got {self.silent_after_s}")

    def streams(self) -> tuple[str, ...]:
        got = tuple(s.strip() for s in self.sync.split(",") if s.strip())
        bad = sorted(set(got) - set(SYNC_STREAMS))
        if bad or "skeleton" not in got:
            raise ValueError(f"sync: streams from {', '.join(SYNC_STREAMS)} with skeleton among "
                             f"them, got {self.sync!r}")
        return got

    def pose(self) -> np.ndarray:
        if self.kinect_pose == "sim":
            from pad.sims.sensors import camera_pose

            return camera_pose()
        try:
            T = np.array([float(v) for v in self.kinect_pose.replace(",", " ").split()])
            return T.reshape(4, 4)
        except ValueError:
            raise ValueError(f"kinect_pose must be 'sim' or 16 numbers (row-major 4×4), got "
                             f"{self.kinect_pose!r}") from None


def _reject(node: Node, key: str, hdr, msg, problem: str) -> None:
    node.reject(S.SchemaError(problem, key=key, schema=msg.SCHEMA))


async def run_actions(node: Node, cfg: ActionsConfig) -> None:
    from pad.core.recognizer import OnlineActionRecognizer, RecognizerModel

    node.subscribe("pad/sensor/skeleton", S.SkeletonFrame)
    node.subscribe("pad/sensor/glove", S.GloveFrame)
    node.subscribe("pad/sensor/force", S.ForceFrame)
    node.subscribe("pad/recog/objects", S.ObjectDetections)
    model = RecognizerModel.load(cfg.model)
    if cfg.reference and cfg.reference not in model.parts:
        raise ValueError(f"actions: parameter 'reference': {cfg.reference!r} is not one of the "
                         f"model's parts ({', '.join(model.parts)})")
    if cfg.high_level and model.high_level is None:
        log.warning("actions: %s has no high-level HMM: the steps are the Bayesian model's "
                    "(retrain with `pad train` for the stage)", cfg.model)
    rec = OnlineActionRecognizer(model, cfg.pose(), cfg.min_on, cfg.min_off, cfg.reference,
                                 cfg.high_level, cfg.min_windows or None)
    actions = list(rec.model.actions)
    low = node.publisher("pad/recog/low", S.ActionLikelihoods)
    mid = node.publisher("pad/recog/mid", S.ActionPosterior)
    steps = node.publisher("pad/recog/step", S.RecognizedStep)
    await node.ready()

    def put_step(step, t_src):
        if step is not None:
            steps.put(S.RecognizedStep(
                index=step.index, action=step.action, part=step.part, tool=step.tool or "",
                t_start=step.t_start_ns, t_end=step.t_end_ns, windows=step.windows,
                low_level=step.low_level, confidence=step.confidence, actions=actions,
                posterior=np.array(step.posterior), mid_action=step.mid_level[0],
                mid_part=step.mid_level[1], mid_tool=step.mid_level[2],
                high_level_p=step.high_level_p), t_src=t_src)

    import time

    from pad.core.sync import SensorTimeMerge

    # Every stream is taken in sensor-time order, whatever order the bus interleaved them in
    # (core.sync): a frame meets the glove, force and objects of its time — object detections
    # come seconds after the body frames of the same time (a scene takes ≈0.5–1.7 s to recognize),
    # so body frames wait for the scan at or after their time. The same recording always gives
    # the same script.
    merge = SensorTimeMerge(cfg.streams(), cfg.max_wait_s or float("inf"),
                            silent_after_s=cfg.silent_after_s or float("inf"),
                            may_fall_silent=("skeleton", "glove", "force"),
                            # the next scene is ordered at T + 1: the frame at T goes with scene T
                            closed_at_mark=("objects",) if "objects" in cfg.streams() else ())
    state = {"last_t": 0, "last_det": -(1 << 62)}

    def process(key, hdr, msg):
        if isinstance(msg, S.ObjectDetections):
            if msg.fresh:   # a repeat only moves the merge's sensor time on
                rec.objects(msg.labels, msg.classes, msg.T_world_object[:, :3, 3])
            return
        if isinstance(msg, S.GloveFrame):
            rec.glove(msg.angles)
            return
        if isinstance(msg, S.ForceFrame):
            rec.force(msg.force, msg.valid)
            return
        if msg.arm_angles is None:
            from pad.core.kinect import arm_angles

            try:
                angles = arm_angles(msg.joints)
            except ValueError as e:
                _reject(node, key, hdr, msg, str(e))
                return
        else:
            angles = msg.arm_angles
        try:
            out = rec.skeleton(msg.joints, angles, hdr.t_src)
        except ValueError as e:
            _reject(node, key, hdr, msg, str(e))
            return
        state["last_t"] = hdr.t_src
        if out.loglik is None:
            return
        low.put(S.ActionLikelihoods(actions=actions, loglik=out.loglik[rec.cols],
                                    threshold_loglik=float(out.loglik[-1]),
                                    likelihood=out.likelihood, detected=out.detected),
                t_src=hdr.t_src)
        mid.put(S.ActionPosterior(actions=actions, posterior=out.posterior, part=out.part,
                                  tool=out.tool,
                                  decision=actions[int(out.posterior.argmax())]
                                  if out.detected else ""), t_src=hdr.t_src)
        put_step(out.step, hdr.t_src)

    def release(items):
        for stream, silent in merge.changes:
            node.degraded(stream, (f"no {stream} message for {cfg.silent_after_s:g} s while the "
                                   "other streams send: recognizing without it")
                          if silent else f"{stream} messages again", recovered=not silent)
        merge.changes.clear()
        for k, h, m in items:
            process(k, h, m)

    async for key, hdr, msg in node.messages(idle_s=0.5):
        now = time.monotonic()
        if key is None:
            release(merge.ready(now))
            if node.sources_finished:   # upstream is done and idle: release all, close the step
                release(merge.flush())
                put_step(rec.flush(), state["last_t"])
            continue
        stream = _STREAM_OF[msg.SCHEMA]
        if stream not in merge.streams:   # not merged: applied as it comes
            process(key, hdr, msg)
            continue
        try:
            if stream == "objects":   # scene at T: the objects of the frames in (T_prev, T]
                merge.push(stream, hdr.t_src, (key, hdr, msg), state["last_det"] + 1, now)
                state["last_det"] = hdr.t_src
            else:
                merge.push(stream, hdr.t_src, (key, hdr, msg), now=now)
        except ValueError as e:
            _reject(node, key, hdr, msg, str(e))
            continue
        release(merge.ready(now))
    release(merge.flush())
    put_step(rec.flush(), state["last_t"])


@dataclass(frozen=True)
class ObjectsConfig:
    confusion: str = ""        # the recognizer's measured confusion (JSON); "" = the packaged one
    track_radius_m: float = 0.12   # a detection this close to a track of its class continues it
    scan_every_s: float = 2.0  # [s, sensor clock] recognize a scene at most this often
    search_every: int = 4      # every Nth recognized scene is searched afresh; in the others the
    #                            objects resting where they were are confirmed first and the
    #                            unchanged clusters that held nothing skipped (SceneMemory)
    templates: str = "red board,bolt,nut,screw,hammer,wrench,screwdriver"  # the objects whose
    #                            Lazy Susan views must all be in before a scene is recognized

    def __post_init__(self):
        from pad.sims import catalog

        if self.search_every < 1:
            raise ValueError(f"search_every must be ≥ 1, got {self.search_every}")

        for n in (n.strip() for n in self.templates.split(",")):
            if n:
                try:
                    catalog.get(n)
                except ValueError as e:
                    raise ValueError(f"templates: {e}") from None
    seed: int = 0


async def run_objects(node: Node, cfg: ObjectsConfig) -> None:
    from pad.core.bayes import class_posterior
    from pad.core.objects import (RecognitionStopped, SceneMemory, TemplateLibrary,
                                  recognize_with_memory)
    from pad.core.tracking import ObjectTracks
    from pad.evals.cli import OBJECT_CONFUSION, load_object_context
    from pad.sims import rgbd, scans

    node.subscribe("pad/sensor/cloud", S.PointCloud)
    node.subscribe("pad/sensor/templates", S.PointCloud)
    ctx, _ = load_object_context(cfg.confusion or str(OBJECT_CONFUSION))
    lib = TemplateLibrary(seed=cfg.seed)
    tracks = ObjectTracks(cfg.track_radius_m)
    pub = node.publisher("pad/recog/objects", S.ObjectDetections)
    await node.ready()
    wanted = {n.strip(): rgbd.template_views(n.strip()) for n in cfg.templates.split(",")
              if n.strip()}
    views: dict[str, set[int]] = {}
    waiting: list = []          # scene clouds that came before the templates were all in
    state = {"next_t": 0, "live": [], "scans": 0, "memory": SceneMemory()}

    def complete() -> bool:
        return all(len(views.get(n, ())) >= k for n, k in wanted.items())

    def scene(key, hdr, msg) -> bool:
        # one detection message per scene cloud, so the action recognizer's sensor-time merge
        # advances at the cloud rate: recognized in this cloud, or (skipped: the last scan's
        # slot is still running) the tracks as they stand. A stop is heard within the search,
        # between templates (it takes seconds, holding the loop: the launcher reads the stale
        # heartbeat as busy, as it must); False if stopped
        fresh = hdr.t_src >= state["next_t"]
        if fresh:
            if node.stopping:
                return False
            state["next_t"] = hdr.t_src + int(cfg.scan_every_s * 1e9)
            memory = SceneMemory() if state["scans"] % cfg.search_every == 0 else state["memory"]
            state["scans"] += 1
            try:
                dets, state["memory"] = recognize_with_memory(
                    msg.xyz, msg.rgb, msg.T_world_camera, lib, memory, seed=cfg.seed,
                    should_stop=lambda: node.stopping)
            except RecognitionStopped:
                return False
            except ValueError as e:
                node.reject(S.SchemaError(str(e), key=key, schema=msg.SCHEMA))
                return True
            state["live"] = tracks.update(dets, msg.xyz, msg.T_world_camera, lib)
        live = state["live"]
        post = np.array([class_posterior(ctx.classes.index(t.cls), ctx.p_decided)
                         if t.cls in ctx.classes else np.full(len(ctx.classes),
                                                              1 / len(ctx.classes))
                         for t in live]).reshape(len(live), len(ctx.classes))
        pub.put(S.ObjectDetections(
            labels=[t.label for t in live], classes=[t.cls for t in live],
            T_world_object=np.array([t.T_world_object for t in live]).reshape(-1, 4, 4),
            fitness=np.clip(np.array([t.fitness for t in live], float), 0, 1),
            rmse=np.array([t.rmse for t in live], float), vocabulary=list(ctx.classes),
            posterior=post, fresh=fresh), t_src=hdr.t_src)
        return True

    def handle(key, hdr, msg) -> bool:
        """Take one message; False if a stop cut its scene's recognition short."""
        if msg.mode == "template":
            # the Lazy Susan protocol of 4.3.1: views at equal turns, 2 or 4 by symmetry
            try:
                n = rgbd.template_views(msg.label)
                T_wo = scans.turntable_pose(2 * np.pi * msg.view / n)
                lib.add_view(msg.label, msg.xyz, msg.rgb, msg.T_world_camera, T_wo)
            except ValueError as e:
                node.reject(S.SchemaError(str(e), key=key, schema=msg.SCHEMA, field="label"))
                return True
            views.setdefault(msg.label, set()).add(msg.view)
            if complete():
                node.models_ready()     # a demonstrator waiting for the templates may begin
            return True
        if not complete() or waiting:   # the Lazy Susan views are still coming, or scenes
            waiting.append((key, hdr, msg))   # held for them are still being worked off
            if len(waiting) == 10 and not complete():   # say so once, and what is missing
                missing = [n for n, k in wanted.items() if len(views.get(n, ())) < k]
                node.reject(S.SchemaError(
                    f"10 scene clouds held: no Lazy Susan views yet of {', '.join(missing)} "
                    "(parameter 'templates' lists them)", key=key, schema=msg.SCHEMA))
            return True
        return scene(key, hdr, msg)

    # a stop ends the work at once: the queue's scenes would each cost seconds, for nobody
    async for key, hdr, msg in node.messages(drain_on_stop=False):
        if not handle(key, hdr, msg):
            return
        # the held scenes one at a time, the inbox taken between them: a backlog of tens of
        # seconds must not stall Zenoh's thread on a full inbox (its lease would lapse and the
        # link close, losing what was in flight)
        while waiting and complete():
            if not scene(*waiting.pop(0)):
                return
            for item in node.drain():
                if not handle(*item):
                    return
            if not await node.sleep(0):   # stopped: the held scenes are not recognized
                return
