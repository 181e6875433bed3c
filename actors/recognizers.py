"""The recognizer actors: thin shells over :mod:`pad.core.recognizer` and :mod:`pad.core.objects`.

``actions``: keys in ``pad/sensor/skeleton``, ``pad/sensor/glove``, ``pad/sensor/force``,
``pad/recog/objects``; keys out ``pad/recog/low`` (every window's HMM scores),
``pad/recog/mid`` (the Bayesian posterior with part and tool) and ``pad/recog/step`` (each step
when it has finished). A bad frame (NaN joints, wrong shape, time going backwards) is rejected
with the reason on ``pad/error/<actor>`` and the actor carries on.

``objects``: keys in ``pad/sensor/cloud`` (Lazy Susan templates, then scene clouds); key out
``pad/recog/objects``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pad import schemas as S

from .runtime import Node


@dataclass(frozen=True)
class ActionsConfig:
    model: str = "pad-out/models/pad-actions"   # folder written by `pad train`
    kinect_pose: str = "sim"    # T_world_kinect: "sim" (the simulated Kinect's) or 16 numbers
    min_on: int = 5             # windows detected in a row to start a step
    min_off: int = 10           # windows not detected in a row to end it

    def __post_init__(self):
        self.pose()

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
    rec = OnlineActionRecognizer(RecognizerModel.load(cfg.model), cfg.pose(), cfg.min_on,
                                 cfg.min_off)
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
                posterior=np.array(step.posterior)), t_src=t_src)

    last_t = 0
    async for key, hdr, msg in node.messages():
        if isinstance(msg, S.GloveFrame):
            rec.glove(msg.angles)
        elif isinstance(msg, S.ForceFrame):
            rec.force(msg.force, msg.valid)
        elif isinstance(msg, S.ObjectDetections):
            rec.objects(msg.labels, msg.classes, msg.T_world_object[:, :3, 3])
        elif isinstance(msg, S.SkeletonFrame):
            if msg.arm_angles is None:
                from pad.core.kinect import arm_angles

                try:
                    angles = arm_angles(msg.joints)
                except ValueError as e:
                    _reject(node, key, hdr, msg, str(e))
                    continue
            else:
                angles = msg.arm_angles
            try:
                out = rec.skeleton(msg.joints, angles, hdr.t_src)
            except ValueError as e:
                _reject(node, key, hdr, msg, str(e))
                continue
            last_t = hdr.t_src
            if out.loglik is None:
                continue
            n = len(actions)
            low.put(S.ActionLikelihoods(actions=actions, loglik=out.loglik[rec.cols],
                                        threshold_loglik=float(out.loglik[-1]),
                                        likelihood=out.likelihood, detected=out.detected),
                    t_src=hdr.t_src)
            mid.put(S.ActionPosterior(actions=actions, posterior=out.posterior, part=out.part,
                                      tool=out.tool,
                                      decision=actions[int(out.posterior.argmax())]
                                      if out.detected and n else ""), t_src=hdr.t_src)
            put_step(out.step, hdr.t_src)
    put_step(rec.flush(), last_t)


@dataclass(frozen=True)
class ObjectsConfig:
    confusion: str = ""        # the recognizer's measured confusion (JSON); "" = the packaged one
    track_radius_m: float = 0.12   # a detection this close to one of the same class is that one
    seed: int = 0


class _Tracks:
    """Stable instance labels across scans: a detection keeps the label of the nearest earlier
    detection of its class within ``radius`` (objects move between scans while carried)."""

    def __init__(self, radius: float):
        self.radius = radius
        self.last: dict[str, tuple[str, np.ndarray]] = {}
        self.count: dict[str, int] = {}

    def label(self, cls: str, p: np.ndarray, taken: set[str]) -> str:
        best, dist = None, self.radius
        for lab, (c, q) in self.last.items():
            d = float(np.linalg.norm(q - p))
            if c == cls and lab not in taken and d <= dist:
                best, dist = lab, d
        if best is None:
            self.count[cls] = self.count.get(cls, 0) + 1
            best = f"{cls}#{self.count[cls]}"
        self.last[best] = (cls, p.copy())
        return best


async def run_objects(node: Node, cfg: ObjectsConfig) -> None:
    from pad.core.bayes import class_posterior
    from pad.core.objects import TemplateLibrary, recognize
    from pad.evals.cli import OBJECT_CONFUSION, load_object_context
    from pad.sims import rgbd, scans

    node.subscribe("pad/sensor/cloud", S.PointCloud)
    ctx, _ = load_object_context(cfg.confusion or str(OBJECT_CONFUSION))
    lib = TemplateLibrary(seed=cfg.seed)
    tracks = _Tracks(cfg.track_radius_m)
    pub = node.publisher("pad/recog/objects", S.ObjectDetections)
    await node.ready()
    async for key, hdr, msg in node.messages():
        if msg.mode == "template":
            # the Lazy Susan protocol of 4.3.1: views at equal turns, 2 or 4 by symmetry
            try:
                n = rgbd.template_views(msg.label)
                T_wo = scans.turntable_pose(2 * np.pi * msg.view / n)
                lib.add_view(msg.label, msg.xyz, msg.rgb, msg.T_world_camera, T_wo)
            except ValueError as e:
                node.reject(S.SchemaError(str(e), key=key, schema=msg.SCHEMA, field="label"))
            continue
        if len(lib) == 0:
            node.reject(S.SchemaError("a scene cloud arrived before any template",
                                      key=key, schema=msg.SCHEMA, field="mode"))
            continue
        try:
            dets = recognize(msg.xyz, msg.rgb, msg.T_world_camera, lib, seed=cfg.seed)
        except ValueError as e:
            node.reject(S.SchemaError(str(e), key=key, schema=msg.SCHEMA))
            continue
        taken: set[str] = set()
        labels = []
        for d in dets:
            labels.append(tracks.label(d.name, d.position, taken))
            taken.add(labels[-1])
        post = np.array([class_posterior(ctx.classes.index(d.name), ctx.p_decided)
                         if d.name in ctx.classes else np.full(len(ctx.classes),
                                                               1 / len(ctx.classes))
                         for d in dets]).reshape(len(dets), len(ctx.classes))
        pub.put(S.ObjectDetections(
            labels=labels, classes=[d.name for d in dets],
            T_world_object=np.array([d.T_world_object for d in dets]).reshape(-1, 4, 4),
            fitness=np.clip(np.array([d.fitness for d in dets], float), 0, 1),
            rmse=np.array([d.rmse for d in dets], float), vocabulary=list(ctx.classes),
            posterior=post), t_src=hdr.t_src)
