"""The online action recognizer over a recorded session, without the bus: what the ``actions``
actor would publish for it, and which recognized step answers each true one.

Object context as the objects actor gives it: every 2 s, the objects resting on the table — one
that moved by 3 mm or more over the last 0.5 s is in the hand and not seen, as the scene
recognizer finds only objects on the table — each instance's class drawn once from the object
recognizer's measured confusion (``model.p_decided``), as in the recognition evaluations.
"""
from __future__ import annotations

import numpy as np

from pad.core.recognizer import OnlineActionRecognizer, RecognizerModel, Step
from pad.sims.sensors import camera_pose

from .recordings import Recording

#: skeleton frames (20 Hz) between object scans: the objects actor's ``scan_every_s`` = 2 s
SCAN_EVERY = 40


def recognize(model: RecognizerModel, rec: Recording, seed: int, reference: str = "red board",
              high_level: bool = True) -> list[tuple[int, Step]]:
    """(skeleton frame it finished at, step) for every step the online recognizer finds in
    ``rec``; the object classes drawn from ``seed``."""
    ctx_rng = np.random.default_rng([seed, 5])
    r = OnlineActionRecognizer(model, camera_pose(), reference=reference, high_level=high_level)
    decided = {o: (o if o not in model.object_classes else model.object_classes[int(
        ctx_rng.choice(len(model.object_classes),
                       p=model.p_decided[model.object_classes.index(o)]))])
        for o in rec.objects}
    labels = list(rec.objects)
    steps = []
    for k in range(len(rec.X)):
        for i in range(max((k - 1) * 5 + 1, 0), k * 5 + 1):
            r.glove(rec.glove[i])
            r.force(rec.force[i], rec.force_valid[i])
        if k % SCAN_EVERY == 0:   # the objects actor's scans: what rests on the table
            still = np.linalg.norm(rec.obj_pos[k] - rec.obj_pos[max(k - 10, 0)], axis=1) < 0.003
            r.objects([o for o, s in zip(labels, still) if s],
                      [decided[o] for o, s in zip(labels, still) if s], rec.obj_pos[k][still])
        out = r.skeleton(rec.joints[k], rec.arm_angles[k], frame_time_ns(k))
        if out.step is not None:
            steps.append((k, out.step))
    last = r.flush()
    if last is not None:
        steps.append((len(rec.X) - 1, last))
    return steps


def frame_time_ns(k: int) -> int:
    """Sensor time of skeleton frame ``k`` (20 Hz, the first at 50 ms)."""
    return (k + 1) * 50_000_000


def answering(rec: Recording, steps: list) -> list:
    """For each true segment of ``rec``, the recognized step overlapping it most in time (None:
    the action was not detected)."""
    return best_overlap([(frame_time_ns(seg.f0), frame_time_ns(seg.f1 - 1))
                         for seg in rec.segments], steps)


def best_overlap(spans: list[tuple[int, int]], steps: list) -> list:
    """For each true time span (t0, t1) [ns], the step (anything with ``t_start_ns`` and
    ``t_end_ns``: a recognized step, a compiled script step) overlapping it most; None if none
    overlaps."""
    out = []
    for t0, t1 in spans:
        best, overlap = None, 0
        for s in steps:
            o = min(t1, s.t_end_ns) - max(t0, s.t_start_ns)
            if o > overlap:
                best, overlap = s, o
        out.append(best)
    return out


def true_triple(seg, reference: str = "red board") -> tuple[str, str, str]:
    """(action, part, tool) of a true segment as the high level names it: a step on the
    reference part has the part '' (the recognizer never names the reference as the part)."""
    return (seg.action, "" if seg.target == reference else seg.target, seg.tool or "")


def triple(step: Step, level: str = "final") -> tuple[str, str, str]:
    """(action, part, tool) of a step at the ``final`` level (what the step decides) or the
    ``mid`` level (the Bayesian model's, before the high-level HMM)."""
    return step.mid_level if level == "mid" else (step.action, step.part, step.tool)
