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

    rec = OnlineActionRecognizer(RecognizerModel.load(cfg.model), cfg.pose(), cfg.min_on,
                                 cfg.min_off)
    actions = list(rec.model.actions)
    low = node.publisher("pad/recog/low", S.ActionLikelihoods)
    mid = node.publisher("pad/recog/mid", S.ActionPosterior)
    steps = node.publisher("pad/recog/step", S.RecognizedStep)
    node.subscribe("pad/sensor/skeleton", S.SkeletonFrame)
    node.subscribe("pad/sensor/glove", S.GloveFrame)
    node.subscribe("pad/sensor/force", S.ForceFrame)
    node.subscribe("pad/recog/objects", S.ObjectDetections)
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
