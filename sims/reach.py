"""Can each subject reach the work? (``pad sim reach``)

The simulator asks the arm's IK for a palm path (reach, grasp, carry, the action's strokes); where
the path lies beyond a subject's arm the IK misses it (:attr:`Timeline.ik_residual`, the palm's
position error [m]). An object in the hand follows the reached palm, so a miss does not lose the
tool, but it does bend the motion: a saw stroke out of reach becomes a stroke in the air. This
report renders sessions with an evaluation's scenario, subjects and session seeds (``pad eval
fine`` / ``pad-actions`` / ``breakfast``; each action performed at least ``repeats`` times,
where the evaluations use 10 and 4 — breakfast 6 and 3 — for the training subject and each test
subject) and prints, per subject and action,
the worst miss *during* the action and *on the way to it* (the reach, the grasp of its tool or
part, the carry), so that a layout or a subject that the arm cannot serve shows as a number; and
per subject how far the torso bent over the table to reach (:meth:`HumanModel.lean_to_reach`):
the largest bend beyond the subject's own lean [°] and the share of the session bent over 1°.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from pad.core.anthropometry import Subject

from . import scenario as sc


def session_misses(tl: sc.Timeline) -> dict[str, dict[str, list[float]]]:
    """action → {"action": [worst miss during each execution], "approach": [worst miss between
    the previous execution's end and this one's start]} [m]."""
    if tl.ik_residual is None:
        raise ValueError("the timeline carries no IK residual")
    res = np.asarray(tl.ik_residual, float)
    out: dict[str, dict[str, list[float]]] = {}
    prev = 0
    for s in tl.segments:
        i0 = min(int(np.floor(s.t0 * tl.rate)), len(res) - 1)
        i1 = max(min(int(np.ceil(s.t1 * tl.rate)), len(res)), i0 + 1)
        r = out.setdefault(s.action, {"action": [], "approach": []})
        r["action"].append(float(res[i0:i1].max()))
        r["approach"].append(float(res[prev:i0].max()) if i0 > prev else 0.0)
        prev = i1
    return out


def reach_report(scenario: str, subjects: tuple[Subject, ...], repeats: int, seed: int,
                 progress: Callable[[str], None] = lambda s: None) -> dict:
    """Per subject: per action the median and worst miss during it and on the way to it [mm],
    from one session each, seeded as the evaluations seed theirs (:func:`scenario.session_seed`:
    the first subject's training session, the others' test sessions)."""
    if repeats < 1:
        raise ValueError(f"repeats must be ≥ 1, got {repeats}")
    if not subjects:
        raise ValueError("reach needs at least one subject")
    out = {}
    for i, subj in enumerate(subjects):
        s = sc.session_seed(seed, "train") if i == 0 else sc.session_seed(seed, "test", i - 1)
        progress(f"{scenario}: subject {subj.id}")
        tl = sc.session(scenario, subj, repeats, s)
        misses = session_misses(tl)
        lean = np.zeros(tl.n) if tl.lean is None else np.asarray(tl.lean)
        out[subj.id] = {
            # the torso's bend over the table beyond the subject's own lean
            "lean_max_deg": round(float(np.rad2deg(lean.max())), 1),
            "lean_share": round(float(np.mean(lean > np.deg2rad(1.0))), 3),
            "height_cm": round(subj.height_m * 100, 1),
            "actions": {a: {k: {"median_mm": round(1000 * float(np.median(v)), 1),
                                "max_mm": round(1000 * float(np.max(v)), 1)}
                            for k, v in r.items()} for a, r in sorted(misses.items())},
            "worst_mm": round(1000 * max(max(max(v) for v in r.values())
                                         for r in misses.values()), 1)}
    return out
