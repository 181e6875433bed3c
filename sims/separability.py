"""How separable are the simulated actions on motion alone? (``pad sim separability``)

For each action, many executions by several subjects are rendered and observed through the
simulated sensors; each execution becomes a fixed-length feature vector of motion-only channels,
time-normalised to ``n_points`` samples. A nearest-centroid classifier is trained on the first
subject and tested on the others (the dissertation's protocol), within each group of actions.
The hard groups — the dissertation's confusions — should come out hard (≤ 0.75), and a group of
distinct actions easy.

Channels: ``arm`` = the Kinect's 4 angles of the acting arm; ``fingers`` = the glove's index and
thumb angles. Forces are deliberately left out: the point is what *motion* alone can tell.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from pad.core.anthropometry import Subject
from pad.core.parallel import process_map

from . import actions as A
from . import scenario as sc
from . import sensors as M

#: groups and the motion channels that the dissertation's confusion is about
GROUPS: dict[str, tuple[tuple[str, ...], str]] = {
    "pour/stir/fill (arm)": (("pour", "stir", "fill"), "arm"),
    "sawing/rasping (arm)": (("sawing", "rasping"), "arm"),
    "screwing/fixing (fingers)": (("screwing", "fixing"), "fingers"),
    "distinct: hammering/wrenching/drilling/inserting (arm)":
        (("hammering", "wrenching", "drilling", "inserting"), "arm"),
    "distinct: drink/shake/eat (arm)": (("drink", "shake", "eat"), "arm"),
}
HARD = ("pour/stir/fill (arm)", "sawing/rasping (arm)", "screwing/fixing (fingers)")

SIDE = {a: (1 if a in A.BREAKFAST_ACTIONS else -1) for a in A.ACTIONS}


@dataclass(frozen=True)
class Execution:
    action: str
    subject: str
    arm: np.ndarray       # (T, 4) Kinect angles of the acting arm at 20 Hz [rad]
    fingers: np.ndarray   # (T, 6) glove index and thumb angles at 100 Hz [rad]


def record_executions(action: str, subject: Subject, n: int, seed: int) -> list[Execution]:
    """``n`` executions of ``action`` by ``subject``, each in its own short scenario."""
    spec = A.get(action)
    target = sc.FINE_TARGETS.get(action, spec.targets)[0]
    out = []
    kin, glove = M.KinectModel(), M.GloveModel()
    T_wc = M.camera_pose()
    for k in range(n):
        rng = np.random.default_rng([seed, k])
        step = sc.Step(action, target, spec.tool, "red board" if action in ("inserting", "aligning") else None)
        tl = sc.render([step], subject, int(rng.integers(2**31)), side=SIDE[action])
        seg = tl.segments[0]
        i0, i1 = int(seg.t0 * tl.rate), int(seg.t1 * tl.rate)
        joints = sc.kinect_joints(tl)[i0:i1:5]
        skel, _, ang = kin.observe(joints, T_wc, rng)
        arm_idx = slice(4, 8) if tl.side == 1 else slice(0, 4)
        g = glove.observe(tl.fingers[i0:i1], tl.q_acting()[i0:i1], rng)
        out.append(Execution(action, subject.id, ang[:, arm_idx].astype(float),
                             g[:, :2, :].reshape(len(g), 6).astype(float)))
    return out


def features(ex: Execution, channel: str, n_points: int = 20) -> np.ndarray:
    """Per channel: the time-normalised curve, its mean, its spread, and its speed.

    The curve (``n_points`` samples over the action) carries the motion's shape; mean and spread
    the posture and amplitude; the spread of the differences how fast it moves.
    """
    x = ex.arm if channel == "arm" else ex.fingers
    src = np.linspace(0, 1, len(x))
    dst = np.linspace(0, 1, n_points)
    curve = np.stack([np.interp(dst, src, x[:, j]) for j in range(x.shape[1])], -1)
    speed = np.abs(np.diff(x, axis=0)).mean(0) * len(x) / max(len(x) - 1, 1)
    return np.concatenate([(curve - curve.mean(0)).ravel(), x.mean(0), x.std(0), speed])


def nearest_centroid_accuracy(train: list[Execution], test: list[Execution], classes, channel: str
                              ) -> tuple[float, np.ndarray]:
    """Accuracy and confusion matrix (rows true, columns predicted) of a nearest-centroid
    classifier on standardised features."""
    Xtr = np.array([features(e, channel) for e in train])
    mu, sd = Xtr.mean(0), Xtr.std(0) + 1e-9
    cent = np.array([((Xtr[[e.action == c for e in train]] - mu) / sd).mean(0) for c in classes])
    conf = np.zeros((len(classes), len(classes)), int)
    for e in test:
        x = (features(e, channel) - mu) / sd
        pred = int(np.argmin(((cent - x) ** 2).sum(1)))
        conf[classes.index(e.action), pred] += 1
    return float(np.trace(conf) / conf.sum()), conf


def _record_job(job: tuple[str, Subject, int, int]) -> list[Execution]:
    return record_executions(*job)


def separability(subjects: tuple[Subject, ...], n_train: int, n_test: int, seed: int,
                 progress: Callable[[str], None] = lambda s: None,
                 groups: tuple[str, ...] | None = None, workers: int | None = None) -> dict:
    """Train on ``subjects[0]`` (``n_train`` executions per action), test on the others.

    ``groups`` (default: all of :data:`GROUPS`) chooses which groups to score; only their actions
    are rendered. The renderings run on ``workers`` processes (default one per core); each
    (action, subject) has its own seed, so the result does not depend on ``workers``.
    """
    if len(subjects) < 2:
        raise ValueError("separability needs a training subject and at least one test subject")
    groups = tuple(GROUPS) if groups is None else tuple(groups)
    unknown = [g for g in groups if g not in GROUPS]
    if unknown:
        raise ValueError(f"unknown group(s) {unknown}; the groups are {list(GROUPS)}")
    needed = sorted({a for g in groups for a in GROUPS[g][0]})
    jobs = [(a, s, n_train if j == 0 else n_test, seed + 1000 * j + sum(map(ord, a)))
            for a in needed for j, s in enumerate(subjects)]
    progress(f"rendering {len(jobs)} sets of executions")
    done = process_map(_record_job, jobs, workers,
                       lambda d, n: progress(f"{d}/{n} sets of executions rendered"))
    data = {(a, s.id): ex for (a, s, _, _), ex in zip(jobs, done)}
    out = {}
    for name in groups:
        acts, channel = GROUPS[name]
        train = [e for a in acts for e in data[(a, subjects[0].id)]]
        test = [e for a in acts for s in subjects[1:] for e in data[(a, s.id)]]
        acc, conf = nearest_centroid_accuracy(train, test, list(acts), channel)
        out[name] = {"actions": list(acts), "channel": channel, "accuracy": round(acc, 3),
                     "chance": round(1 / len(acts), 3), "hard": name in HARD,
                     "confusion": conf.tolist()}
    return out
