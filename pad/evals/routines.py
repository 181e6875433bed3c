"""``pad eval routines``: the online recognizer's high level on assembly routines (PAD's
Table 3.5).

Each test subject performs ``routines`` assembly routines drawn from the assembly chains
(:func:`pad.sims.scenario.assembly_routine`, seeds of the test role, never the training's), each
one demonstration from a fresh table. The trained recognizer (``pad train``: subject 1) runs
online over each (:mod:`pad.evals.online`, the objects actor's 2 s scans); every true step is
answered by the recognized step overlapping it most. Three levels are scored on the same steps:
the Bayesian model's decision (mid level), the high-level HMM's online filter (what the
``actions`` actor publishes), the same HMM deciding each step once the next one is in
(fixed-lag smoothing, lag 1) and Viterbi over the finished routine. A step is right when its
action is (the confusion tables), and in the triple figures (overall and per subject) when
action, part and tool all are.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from pad.core.anthropometry import subject_set
from pad.core.recognizer import RecognizerModel
from pad.training import routine_seed

from . import report
from .actions import LAG1
from .online import answering, recognize, triple, true_triple
from .recordings import record_many

REFERENCE = "red board"
LEVELS = ("Bayesian model", "high-level HMM (online filter)", LAG1, "high-level HMM, Viterbi")


def evaluate_routines(model_dir: str, routines: int = 8, test_subjects: str = "fine:2,3,4,5",
                      seed: int = 0, progress: Callable[[str], None] = lambda s: None) -> dict:
    model = RecognizerModel.load(model_dir)
    if model.high_level is None:
        raise ValueError(f"{model_dir}: the model has no high-level HMM (retrain it with "
                         "`pad train`)")
    if not 1 <= routines < 1000:
        raise ValueError(f"--routines must be in 1..999, got {routines}")
    subjects = subject_set(test_subjects)
    if not subjects:
        raise ValueError(f"--test-subjects {test_subjects!r}: no subject to test")
    hh = model.high_level
    acts = model.actions
    jobs = [("assembly", subj, 1, routine_seed(seed, "test", i, r))
            for i, subj in enumerate(subjects) for r in range(routines)]
    progress(f"rendering {len(jobs)} assembly routines ({routines} per test subject)")
    recs = record_many(jobs, progress=lambda d, n: progress(f"rendered {d}/{n} routines"))
    truth: list[int] = []
    dec = {lv: [] for lv in LEVELS}
    right3 = {lv: [] for lv in LEVELS}
    per_subject: dict[str, dict[str, list[float]]] = {}
    for n, ((_, subj, _, s), rec) in enumerate(zip(jobs, recs)):
        if n % max(1, len(recs) // 10) == 0:
            progress(f"recognizing routine {n + 1}/{len(recs)}")
        found = [st for _, st in recognize(model, rec, s, REFERENCE)]
        got = answering(rec, found)
        # Viterbi over the finished routine, each step observed as the online filter observes
        # it (RecognizerModel.observation: its window votes or its decided triple); a step
        # outside the alphabet the filter passes by, and so does this
        seen = [(st, model.observation(st.mid_level, st.votes, st.low_votes)) for st in found]
        seen = [(st, o) for st, o in seen if o is not None]
        o_seen = [o for _, o in seen]
        vit = {st.index: hh.states[k] for (st, _), k in zip(seen, hh.viterbi(o_seen))}
        # one step late: each step decided once the next recognized step is in
        lag1 = {st.index: hh.states[int(p.argmax())]
                for (st, _), p in zip(seen, hh.fixed_lag(o_seen, 1))}
        for seg, st in zip(rec.segments, got):
            t = true_triple(seg, REFERENCE)
            truth.append(acts.index(seg.action))
            picks = {LEVELS[0]: triple(st, "mid") if st else None,
                     LEVELS[1]: triple(st) if st else None,
                     LEVELS[2]: lag1.get(st.index, triple(st, "mid")) if st else None,
                     LEVELS[3]: vit.get(st.index, triple(st, "mid")) if st else None}
            for lv, p in picks.items():
                dec[lv].append(acts.index(p[0]) if p else -1)
                right3[lv].append(p == t)
                per_subject.setdefault(subj.id, {}).setdefault(lv, []).append(p == t)
    levels = {lv: report.summary(report.confusion(truth, d, len(acts)), acts)
              for lv, d in dec.items()}
    return {"evaluation": "routines", "model": str(model_dir), "seed": seed,
            "test_subjects": [s.id for s in subjects], "routines_per_subject": routines,
            "steps": len(truth), "levels": levels,
            "steps_right_action_part_tool": {lv: round(float(np.mean(v)), 3)
                                             for lv, v in right3.items()},
            "per_subject": {s: {lv: round(float(np.mean(v)), 3) for lv, v in d.items()}
                            for s, d in per_subject.items()}}
