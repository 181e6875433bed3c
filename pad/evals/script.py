"""``pad eval script --repeats N``: the six-step task of Table 5.4, N times with different seeds
and subjects, from demonstration to skill script, scored against the ground truth (5.4.3: the
dissertation's states were within 10 mm and 10°).

Each repeat runs the same cores as the actors of ``pad demo``, without the bus: the simulated
session observed by the Kinect, glove and force models → the online action recognizer (object
context: every 2 s, as the objects actor scans, the objects resting on the table — one that
moved by 3 mm or more over the last 0.5 s is in the hand and not seen, as the scene recognizer
finds only objects on the table — each instance's class drawn from the object recognizer's
measured confusion, as in the recognition evaluations) → for each recognized step, a Lazy Susan
scan of the assembled part (its true configuration when the recognizer closed the step) → the
registrar's state estimate → the compiler. A step is right when action, tool and both parts
match the true step it overlaps most.
"""
from __future__ import annotations

import time
from typing import Callable

import numpy as np

from pad.core.anthropometry import FINE_SUBJECTS, subject_set
from pad.core.assembly import StateEstimator
from pad.core.recognizer import RecognizerModel
from pad.core.registration import axis_error_deg, rotation_error_deg
from pad.core.script import ScriptCompiler, decision_confidence
from pad.sims import scans
from pad.sims import scenario as sc

from .online import answering, best_overlap, frame_time_ns, recognize, triple, true_triple
from .recordings import observe

REFERENCE = "red board"
PARTS = ("red board", "bolt", "nut", "screw")


def run_once(model: RecognizerModel, subject, seed: int, models: dict, rng, camera,
             high_level: bool = True) -> dict:
    tl = sc.session("pad", subject, 1, seed)       # Table 5.4's steps, rendered once
    rec, truths = observe(tl, "pad", seed), scans.step_truths(tl, sc.pad_task())
    steps = recognize(model, rec, seed, REFERENCE, high_level)
    est = StateEstimator(seed)
    for name, xyz in models.items():
        est.add_model(name, xyz)
    comp = ScriptCompiler()
    reg_times = []
    for k, st in steps:
        comp.step(st.index, st.action, st.tool, st.part, REFERENCE, st.t_start_ns, st.t_end_ns,
                  decision_confidence(st.confidence, st.high_level_p))
        # the assembled part as it was when the recognizer closed the step, at skeleton frame k
        # (the scanner actor does the same: the request's source time is the step message's);
        # skeleton frame j is at (j + 1)·50 ms, truth frame 5·j at 100 Hz
        f = min(max(int(frame_time_ns(k) // 10_000_000) - 5, 0), tl.n - 1)
        T_wr = scans.pose(tl.obj_pos[f, tl.objects.index(REFERENCE)],
                          float(tl.obj_yaw[f, tl.objects.index(REFERENCE)]))
        attached = {}
        for n in PARTS[1:]:
            j = tl.objects.index(n)
            rel = np.linalg.inv(T_wr) @ scans.pose(tl.obj_pos[f, j], float(tl.obj_yaw[f, j]))
            if abs(rel[0, 3]) < 0.07 and abs(rel[1, 3]) < 0.05 and -0.06 < rel[2, 3] < 0.12:
                attached[n] = rel
        cm = scans.scan_assembly(REFERENCE, attached, rng, camera).xyz
        part = st.part if st.part != REFERENCE else ""
        e = est.estimate(st.index, part, REFERENCE, cm)
        reg_times.append(e["time_s"])
        comp.state(st.index, e["ok"], e["reason"], e["S"], e["fitness"], e["rmse"],
                   e["ambiguous"], REFERENCE)
    rows = []
    compiled = best_overlap([(int(seg.t0 * 1e9), int(seg.t1 * 1e9)) for seg in tl.segments],
                            comp.script.steps)
    for t, seg, best in zip(truths, tl.segments, compiled):
        row = {"action": seg.action, "right": False}
        if best is not None:
            row["right"] = (best.action == seg.action and (best.tool or None) == seg.tool
                            and best.part1 == seg.target and best.part2 == seg.part2)
            if best.T is not None:
                row["dt_mm"] = float(np.linalg.norm(best.T[:3, 3] - t.T_ref_part[:3, 3]) * 1000)
                row["dr_deg"] = (axis_error_deg(best.T, t.T_ref_part, [0, 0, 1]) if best.ambiguous
                                 else rotation_error_deg(best.T, t.T_ref_part))
        rows.append(row)
    # the recognizer's own decisions, before registration: the Bayesian model's and the final
    # (the high level's, when the model has one)
    got = answering(rec, [st for _, st in steps])
    levels = {lv: [st is not None and triple(st, lv) == true_triple(seg, REFERENCE)
                   for seg, st in zip(rec.segments, got)] for lv in ("mid", "final")}
    return {"subject": subject.id, "seed": seed, "steps": rows, "recognized": levels,
            "recognized_steps": len(steps), "registration_s": reg_times}


def evaluate_script(model_dir: str, repeats: int = 10, seed: int = 0, high_level: bool = True,
                    progress: Callable[[str], None] = lambda s: None) -> dict:
    from pad.sims import rgbd

    model = RecognizerModel.load(model_dir)
    rng = np.random.default_rng([seed, 21])
    camera = scans.scanner_camera()
    try:
        progress("scanning the parts on the Lazy Susan")
        models = {n: scans.scan_part(n, rng, camera).xyz for n in PARTS}
        runs = []
        subjects = FINE_SUBJECTS[1:] + subject_set(f"random:{max(repeats, 1)}:{seed + 99}")
        for i in range(repeats):
            subj = subjects[i % len(subjects)]
            progress(f"repeat {i + 1}/{repeats}: subject {subj.id}, seed {seed + i}")
            t0 = time.perf_counter()
            runs.append(run_once(model, subj, seed + 100 + i, models, rng, camera, high_level))
            runs[-1]["wall_s"] = round(time.perf_counter() - t0, 1)
    finally:
        camera.close()
        del rgbd
    allrows = [r for run in runs for r in run["steps"]]
    dts = [r["dt_mm"] for r in allrows if "dt_mm" in r]
    drs = [r["dr_deg"] for r in allrows if "dr_deg" in r]
    regs = [t for run in runs for t in run["registration_s"]]
    per_action = {}
    for r in allrows:
        per_action.setdefault(r["action"], []).append(r["right"])
    return {"evaluation": "script", "repeats": repeats, "seed": seed,
            "steps": len(allrows), "steps_right": int(sum(r["right"] for r in allrows)),
            "share_right": round(float(np.mean([r["right"] for r in allrows])), 3),
            "high_level": high_level and model.high_level is not None,
            "recognized_right": {
                lv: round(float(np.mean([x for run in runs for x in run["recognized"][lv]])), 3)
                for lv in ("mid", "final")},
            "per_action_right": {a: round(float(np.mean(v)), 3) for a, v in per_action.items()},
            "states": len(dts),
            "state_error_mm": {"median": round(float(np.median(dts)), 2) if dts else None,
                               "worst": round(float(np.max(dts)), 2) if dts else None},
            "state_error_deg": {"median": round(float(np.median(drs)), 2) if drs else None,
                                "worst": round(float(np.max(drs)), 2) if drs else None},
            "registration_s": {"median": round(float(np.median(regs)), 3) if regs else None,
                               "worst": round(float(np.max(regs)), 3) if regs else None},
            "runs": runs}
