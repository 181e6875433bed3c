"""Simulated recordings for the recognition evaluations: a subject performs a scenario, and the
simulated Kinect, glove and force sensors observe it (the same sensor models as the actors).

Each :class:`Recording` holds the 20 Hz feature stream the recognizers see, the acting hand's
position from the skeleton, the objects' positions, and — for scoring only — the ground-truth
segments in frames. Rendering is the slow part (≈20× real time per core), so
:func:`record_many` spreads it over processes; every recording is fully determined by its seed.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from pad.core.anthropometry import Subject
from pad.core.features import feature_stream
from pad.core.parallel import process_map
from pad.sims import scenario as sc
from pad.sims import sensors as M


@dataclass(frozen=True)
class TruthSegment:
    action: str
    target: str
    tool: str | None
    part2: str | None
    f0: int          # first feature frame of the action
    f1: int          # one past the last


@dataclass
class Recording:
    subject: str
    scenario: str
    seed: int
    side: int
    X: np.ndarray                 # (T, F) features at 20 Hz (pad.core.features.FEATURES)
    joints: np.ndarray            # (T, 20, 3) the Kinect skeleton, camera frame [m]
    hand: np.ndarray              # (T, 3) acting hand from the skeleton, world frame [m]
    objects: tuple[str, ...]
    obj_pos: np.ndarray           # (T, N, 3) objects at the feature frames [m]
    segments: list[TruthSegment]
    arm_angles: np.ndarray | None = None     # (T, 8) as the Kinect sent them
    glove: np.ndarray | None = None          # (5T, 3, 3) at 100 Hz
    force: np.ndarray | None = None          # (5T, 4) at 100 Hz
    force_valid: np.ndarray | None = None    # (5T, 4)

    def labels(self, actions: tuple[str, ...]) -> np.ndarray:
        """(T,) index into ``actions`` of the action at each frame, −1 outside actions."""
        y = np.full(len(self.X), -1)
        for s in self.segments:
            y[s.f0:s.f1] = actions.index(s.action)
        return y


def record(scenario: str, subject: Subject, repeats: int, seed: int) -> Recording:
    """One session of ``scenario`` (:func:`pad.sims.scenario.session`), observed."""
    return observe(sc.session(scenario, subject, repeats, seed), scenario, seed)


def observe(tl: sc.Timeline, scenario: str, seed: int) -> Recording:
    """A rendered session ``tl`` as the Kinect, glove and force models see it (their noise drawn
    from ``seed``): for a caller that needs the timeline too, without rendering it twice."""
    subject = tl.subject
    kin, glove, force = M.KinectModel(), M.GloveModel(), M.ForceModel()
    ratio = int(round(tl.rate / kin.rate_hz))
    srng = np.random.default_rng([seed, 7])
    T_wc = M.camera_pose()
    skel, _tracked, angles = kin.observe(sc.kinect_joints(tl)[::ratio], T_wc, srng)
    g = glove.observe(tl.fingers, tl.q_acting(), srng)
    f, valid = force.observe(tl.force, srng)
    X = feature_stream(skel, angles, g, f, valid, tl.side, ratio)
    hand_cam = skel[:, 7 if tl.side == -1 else 11].astype(float)
    hand = hand_cam @ T_wc[:3, :3].T + T_wc[:3, 3]
    segs = [TruthSegment(s.action, s.target, s.tool, s.part2,
                         int(np.ceil(s.t0 * kin.rate_hz)), int(np.floor(s.t1 * kin.rate_hz)))
            for s in tl.segments]
    return Recording(subject.id, scenario, seed, tl.side, X, skel, hand, tl.objects,
                     tl.obj_pos[::ratio][:len(X)], segs, angles, g, f, valid)


def _job(args):
    return record(*args)


def record_many(jobs: list[tuple[str, Subject, int, int]], workers: int | None = None,
                progress: Callable[[int, int], None] = lambda done, total: None
                ) -> list[Recording]:
    """Render ``(scenario, subject, repeats, seed)`` jobs, in order, on ``workers`` processes."""
    return process_map(_job, jobs, workers, progress)
