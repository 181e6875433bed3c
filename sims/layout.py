"""Is every layout a table one could lay? (``pad sim layout``)

:func:`pad.sims.scenario.layout_for` places each session's objects on the table. This module
checks the places it gives, as the evaluations lay them (the same session seeds, subjects and
repeats), and counts the layouts where

- two footprints come closer than :data:`~pad.sims.scenario.LAYOUT_CLEARANCE` (the scene camera
  would see one blob),
- an object reaches past the table's side or far edge (``partly``: a corner of its footprint;
  ``centre``: its centre, so a real one would fall; ``wholly``: all of it),
- a part lies behind another object (something between it and the subject, over at least
  :data:`HIDING_OVERLAP` of the part's width: a reach over it).

Pure: only the layouts are drawn, nothing is rendered, so a few hundred layouts take seconds.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from pad.core.anthropometry import Subject

from . import catalog
from . import scenario as sc

EDGES = ("side", "far")
#: [m] an object in front of a part hides it when their stretches of y overlap by this much
HIDING_OVERLAP = 0.01
EXTENTS = ("partly", "centre", "wholly")


@dataclass
class LayoutProblems:
    """What is wrong with one layout (empty lists: nothing)."""

    overlaps: list[tuple[str, str, float]] = field(default_factory=list)  # (a, b, gap [m])
    past: dict[tuple[str, str], list[str]] = field(default_factory=dict)  # (edge, extent) → names
    parts_behind: list[tuple[str, str]] = field(default_factory=list)     # (part, in front of it)
    overhang: dict[str, float] = field(default_factory=dict)  # edge → the most past it [m], ≥ 0

    def any_past(self, edge: str, extent: str) -> bool:
        return bool(self.past.get((edge, extent)))


def layout_problems(layout: dict[str, tuple[np.ndarray, float]]) -> LayoutProblems:
    """Check one layout (name → (position [m, W], yaw [rad]), as :func:`layout_for` gives it)
    against the table (:data:`pad.sims.scenario.TABLE_CORNERS`) and itself."""
    names = [n for n in layout if n in catalog.CATALOG]
    feet = {n: sc.footprint_polygon(n, *layout[n]) for n in names}
    out = LayoutProblems(past={(e, x): [] for e in EDGES for x in EXTENTS},
                         overhang={e: 0.0 for e in EDGES})
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            gap = sc.polygon_gap(feet[a], feet[b])
            if gap < sc.LAYOUT_CLEARANCE - 1e-9:
                out.overlaps.append((a, b, gap))
    for n in names:
        f, c = feet[n], np.asarray(layout[n][0], float)[:2]
        out.overhang["side"] = max(out.overhang["side"],
                                   float(np.abs(f[:, 1]).max() - sc.TABLE_HALF_WIDTH))
        out.overhang["far"] = max(out.overhang["far"], float(f[:, 0].max() - sc.TABLE_FAR_X))
        beyond = {"side": (np.abs(f[:, 1]) > sc.TABLE_HALF_WIDTH, abs(c[1]) > sc.TABLE_HALF_WIDTH),
                  "far": (f[:, 0] > sc.TABLE_FAR_X, c[0] > sc.TABLE_FAR_X)}
        for edge, (corners, centre) in beyond.items():
            for extent, hit in (("partly", corners.any()), ("centre", centre),
                                ("wholly", corners.all())):
                if hit:
                    out.past[(edge, extent)].append(n)
    for p in names:
        if catalog.get(p).kind != "part":
            continue
        for q in names:       # q between p and the subject: all of it nearer (in x), across at
            # least HIDING_OVERLAP of the same stretch of y (straight columns, not lines of
            # sight from the subject: a neighbour in the row whose turned corner passes the
            # part's by a millimetre is not in front of it)
            if q != p and feet[q][:, 0].max() <= feet[p][:, 0].min() and (
                    min(feet[p][:, 1].max(), feet[q][:, 1].max())
                    - max(feet[p][:, 1].min(), feet[q][:, 1].min()) >= HIDING_OVERLAP):
                out.parts_behind.append((p, q))
                break
    return out


def session_layouts(scenario: str, subjects: tuple[Subject, ...], seed: int, train_repeats: int,
                    test_repeats: int, routines: int):
    """(subject, session seed, layout) of every session an evaluation run with ``seed`` lays
    out: for ``fine`` / ``pad-actions`` / ``breakfast`` the first subject's training and held-out
    sessions and each other subject's test session (``pad eval fine`` etc.); for ``assembly`` the
    first subject's ``routines`` held-out routines and each other's ``routines`` test routines
    (``pad train``'s high level, ``pad eval routines``); for ``pad`` / ``four-step`` one session
    per subject with ``seed`` itself (``pad demo --seed``)."""
    from pad.training import routine_seed

    if scenario in ("pad", "four-step"):
        jobs = [(s, seed, 1) for s in subjects]
    elif scenario == "assembly":
        jobs = [(s, routine_seed(seed, "held", 0, r) if i == 0
                 else routine_seed(seed, "test", i - 1, r), 1)
                for i, s in enumerate(subjects) for r in range(routines)]
    else:
        jobs = [(subjects[0], sc.session_seed(seed, role), train_repeats)
                for role in ("train", "held")]
        jobs += [(s, sc.session_seed(seed, "test", i), test_repeats)
                 for i, s in enumerate(subjects[1:])]
    for subj, s, repeats in jobs:
        # as sc.session draws them: the steps from the seed, then the layout from it afresh
        steps, side = sc.steps_for(scenario, np.random.default_rng(s), repeats)
        yield subj, s, sc.layout_for(steps, side, subj.style.stand_off,
                                     np.random.default_rng(s), reach=subj.height_m / 1.75)


def layout_report(scenario: str, subjects: tuple[Subject, ...], seeds: range,
                  train_repeats: int, test_repeats: int, routines: int = 8,
                  progress: Callable[[str], None] = lambda s: None, examples: int = 5) -> dict:
    """Counts of layouts with each problem (:func:`layout_problems`) over ``seeds``, overall
    and per subject, the most any footprint reaches past the table's side and far edge
    (``overhang_cm``, 0 if none does), the first ``examples`` of each problem (subject, session
    seed, names), so a layout can be rendered again, and ``first_layouts``: each subject's first
    layout of the first seed as (subject id, session seed, name → footprint corners [m, W]) to
    draw."""
    if scenario not in sc.SCENARIOS:
        raise ValueError(f"unknown scenario {scenario!r} (known: {', '.join(sc.SCENARIOS)})")
    if not subjects:
        raise ValueError("a layout report needs at least one subject")
    if min(train_repeats, test_repeats, routines) < 1:
        raise ValueError(f"repeats and routines must be ≥ 1, got train {train_repeats}, test "
                         f"{test_repeats}, routines {routines}")
    if not len(seeds):
        raise ValueError("no seeds to lay out")
    kinds = (["overlap"] + [f"past {e}, {x}" for e in EDGES for x in EXTENTS]
             + ["part behind another object"])
    total = {k: 0 for k in kinds}
    per = {s.id: {"height_cm": round(s.height_m * 100, 1), "layouts": 0, **{k: 0 for k in kinds}}
           for s in subjects}
    shown: dict[str, list] = {k: [] for k in kinds}
    overhang = {e: 0.0 for e in EDGES}
    n, first = 0, []
    for seed in seeds:
        progress(f"{scenario}: seed {seed}")
        for subj, s, lay in session_layouts(scenario, subjects, seed, train_repeats,
                                            test_repeats, routines):
            n += 1
            if seed == seeds.start and subj.id not in {f[0] for f in first}:
                first.append((subj.id, s, {k: sc.footprint_polygon(k, *v) for k, v in lay.items()
                                           if k in catalog.CATALOG}))
            per[subj.id]["layouts"] += 1
            pr = layout_problems(lay)
            overhang = {e: max(overhang[e], pr.overhang[e]) for e in EDGES}
            found = {"overlap": [f"{a}/{b} {1000 * g:.0f} mm" for a, b, g in pr.overlaps],
                     "part behind another object": [f"{p} behind {q}"
                                                    for p, q in pr.parts_behind]}
            found.update({f"past {e}, {x}": pr.past[(e, x)] for e in EDGES for x in EXTENTS})
            for k, what in found.items():
                if what:
                    total[k] += 1
                    per[subj.id][k] += 1
                    if len(shown[k]) < examples:
                        shown[k].append({"subject": subj.id, "session_seed": s,
                                         "objects": what})
    return {"scenario": scenario, "layouts": n, "counts": total, "subjects": per,
            "examples": shown, "seeds": [seeds.start, seeds.stop - 1],
            "overhang_cm": {e: round(100 * v, 1) for e, v in overhang.items()},
            "train_repeats": train_repeats, "test_repeats": test_repeats,
            "routines": routines, "first_layouts": first}
