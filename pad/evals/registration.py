"""Assembly-state evaluation: ``pad eval registration`` (5.4.3: Figs. 5.8, 5.9; Table 5.5;
Eq. 5.13–5.18).

- **Six-step task** (Table 5.4), repeated ``repetitions`` times as the dissertation did (10):
  a subject performs :func:`pad.sims.scenario.pad_task`; after each step the assembled part is
  scanned on the Lazy Susan at a random placement (:func:`pad.sims.scans.scan_assembly`) and the
  state is estimated from the part models (:func:`pad.core.registration.estimate_state`): the red
  board and the bolt for steps 1–3 (Eq. 5.11 at step 1, Eq. 5.10 after), CP3 and the nut for
  step 4, CP4 and the screw for steps 5–6 (Eq. 5.11 when the models change, Eq. 5.10 after),
  the assembled models carried forward from the previous scans. Errors are against the
  timeline's truth (:func:`pad.sims.scans.step_truths`). The part models are scanned afresh for
  every repetition.

  Errors: translation ‖D_est − D_true‖ [mm]; rotation — the full rotation angle, except where the
  estimate reports the part's turn about its axis unobservable (a solid of revolution: the nut,
  the screw), where it is the angle between the estimated and true axes. The square bolt's
  turn, Eq. 5.15's 30° wrench included, is observed (:func:`pad.core.registration.observe_turn`)
  and counted. The red board's two holes are off centre (43 mm and −30 mm), so its 180°
  turn is a different cloud in two hole-sized patches only; :func:`pad.core.registration.
  decide_reference_branch` lets the data decide between the two. Errors are given strictly,
  against the timeline's board frame (``strict``), and modulo that turn (``error``), with the
  share of runs whose estimate took the twin.
- **Table 5.5**: per step, the RMS distance [mm] of the part registration's inliers.
- **Fig. 5.8**: a pure rotation — the assembly (board + hammered bolt) scanned twice, the second
  turned by 30° from several initial angles — registered with only a fraction of each cloud's
  points kept; error of φ (Eq. 5.9) against 30°.
- **Fig. 5.9**: the bolt model registered to a rescan of it flipped / turned by 30°–180° about a
  horizontal axis: ICP alone (no initial alignment), RANSAC alone (the SAC-IA step), and both.
- **Time** of every registration, at about 3,000 points per model.

Plain JSON-able output; same seed → the same numbers (the registrations are seeded and their
results rounded below float noise).
"""
from __future__ import annotations

import time
from typing import Callable

import numpy as np
from scipy.spatial.transform import Rotation

from pad.core import registration as REG
from pad.core.anthropometry import FINE_SUBJECTS
from pad.sims import scans
from pad.sims import scenario as sc

__all__ = ["evaluate_registration", "six_step", "points_kept", "flipped_bolt"]

STEP_MODELS = {0: ("red board", "bolt"), 1: ("red board", "bolt"), 2: ("red board", "bolt"),
               3: ("CP3", "nut"), 4: ("CP4", "screw"), 5: ("CP4", "screw")}
BOARD_TWIN = scans.pose([0.0, 0.0, 0.0], np.pi)  # the red board turned 180° (nearly itself)
FRACTIONS = (0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0)
INITIAL_ANGLES_DEG = (0.0, 90.0, 180.0, 270.0)
FLIP_ANGLES_DEG = (30.0, 60.0, 90.0, 120.0, 150.0, 180.0)
SUCCESS_MM, SUCCESS_DEG = 2.0, 2.0


def _r(x, n=3):
    return None if x is None else round(float(x), n)


def _stats(v) -> dict:
    v = np.asarray([x for x in v if x is not None and np.isfinite(x)], float)
    if len(v) == 0:
        return {"median": None, "max": None, "mean": None, "n": 0}
    return {"median": _r(np.median(v)), "max": _r(v.max()), "mean": _r(v.mean()), "n": int(len(v))}


def _errors(S: np.ndarray, truth: np.ndarray, turn_unobserved: bool) -> tuple[float, float]:
    t = float(np.linalg.norm(S[:3, 3] - truth[:3, 3]) * 1e3)
    if turn_unobserved:
        r = REG.axis_error_deg(S, truth, [0.0, 0.0, 1.0])
    else:
        r = REG.rotation_error_deg(S, truth)
    return t, r


def _state_dict(T: np.ndarray) -> dict:
    s = REG.state_from_transform(T)
    return {"D_x_mm": _r(s["D_x"] * 1e3, 1), "D_y_mm": _r(s["D_y"] * 1e3, 1),
            "D_z_mm": _r(s["D_z"] * 1e3, 1), "psi_deg": _r(np.degrees(s["psi"]), 2),
            "theta_deg": _r(np.degrees(s["theta"]), 2), "phi_deg": _r(np.degrees(s["phi"]), 2)}


def task_setup(seed: int, rep: int, cam):
    """One repetition's set-up: (rng, the step truths, the part models scanned on the Lazy
    Susan, their rotational symmetries). The rng goes on to scan the assembled models."""
    rng = np.random.default_rng([seed, 5, rep])
    subject = FINE_SUBJECTS[rep % len(FINE_SUBJECTS)]
    tl = sc.render(sc.pad_task(), subject, seed=int(rng.integers(1 << 30)))
    truths = scans.step_truths(tl)
    models = {n: scans.scan_part(n, rng, cam).xyz for n in ("red board", "bolt", "nut", "screw")}
    return rng, truths, models, {n: REG.rotational_symmetry(m) for n, m in models.items()}


def six_step(seed: int, repetitions: int, progress: Callable[[str], None] = lambda s: None
             ) -> dict:
    """The six-step task of Table 5.4, ``repetitions`` times (see the module docstring)."""
    if repetitions < 1:
        raise ValueError(f"repetitions must be ≥ 1, got {repetitions}")
    cam = scans.scanner_camera()
    per_step: list[dict] = [dict(t=[], r=[], t_strict=[], r_strict=[], twin=0, rms=[],
                                 rms_ref=[], time=[], time_total=[], fail=[], ok=0, axis_only=0)
                            for _ in range(6)]
    examples: list[dict] = []
    reg_times: list[float] = []
    n_points: list[int] = []
    try:
        for rep in range(repetitions):
            progress(f"six-step task {rep + 1}/{repetitions}: rendering, scanning the parts")
            rng, truths, models, syms = task_setup(seed, rep, cam)
            n_points += [len(m) for m in models.values()]
            carried: dict[str, np.ndarray] = {}
            prev: REG.AssemblyState | None = None
            for i, truth in enumerate(truths):
                progress(f"six-step task {rep + 1}/{repetitions}: step {i + 1} {truth.action}")
                cm = scans.scan_assembly(truth.reference, truth.attached, rng, cam)
                ref_name, part_name = STEP_MODELS[i]
                ref = models.get(ref_name, carried.get(ref_name))
                same_models = prev is not None and i > 0 and STEP_MODELS[i - 1] == STEP_MODELS[i]
                t0 = time.perf_counter()
                if ref is None:
                    st = REG.StateFailure(f"no {ref_name} model (an earlier step failed)",
                                          "reference")
                else:
                    st = REG.estimate_state(
                        ref, models[part_name], cm.xyz, previous=prev if same_models else None,
                        seed=seed + 100 * rep + i, voxel_reference=REG.part_voxel(
                            models["red board"]), reference_sym=syms.get(ref_name),
                        part_sym=syms[part_name])
                dt = time.perf_counter() - t0
                acc = per_step[i]
                acc["time_total"].append(dt)
                if not st.ok:
                    acc["fail"].append(st.reason)
                    prev = None
                    continue
                acc["ok"] += 1
                acc["time"].append(st.reference.time_s + st.part.time_s)
                reg_times += [st.reference.time_s, st.part.time_s]
                acc["rms"].append(st.part.rmse * 1e3)
                acc["rms_ref"].append(st.reference.rmse * 1e3)
                strict = _errors(st.S, truth.T_ref_part, st.symmetry_ambiguous)
                twin = _errors(st.S, BOARD_TWIN @ truth.T_ref_part, st.symmetry_ambiguous)
                acc["axis_only"] += int(st.symmetry_ambiguous)
                use_twin = twin[0] + twin[1] < strict[0] + strict[1]
                best = twin if use_twin else strict
                acc["t"].append(best[0])
                acc["r"].append(best[1])
                acc["t_strict"].append(strict[0])
                acc["r_strict"].append(strict[1])
                acc["twin"] += int(use_twin)
                if rep == 0:
                    examples.append({"step": i + 1, "action": truth.action, "part": part_name,
                                     "reference": ref_name, "case": st.case,
                                     "equation": "5.10" if st.case == 1 else "5.11",
                                     "truth": _state_dict(truth.T_ref_part),
                                     "estimate": _state_dict(st.S),
                                     "symmetry_ambiguous": st.symmetry_ambiguous,
                                     "ambiguous_angle": st.ambiguous_angle})
                prev = st
                if i == 2:
                    carried["CP3"] = REG.carry_forward(cm.xyz, st.T_ref)
                if i == 3:
                    carried["CP4"] = REG.carry_forward(cm.xyz, st.T_ref)
    finally:
        cam.close()
    steps = []
    for i, acc in enumerate(per_step):
        ref_name, part_name = STEP_MODELS[i]
        steps.append({
            "step": i + 1, "action": sc.pad_task()[i].action, "part": part_name,
            "reference": ref_name, "runs": repetitions, "ok": acc["ok"],
            "failures": acc["fail"],
            "error": {"translation_mm": _stats(acc["t"]), "rotation_deg": _stats(acc["r"])},
            "strict": {"translation_mm": _stats(acc["t_strict"]),
                       "rotation_deg": _stats(acc["r_strict"]),
                       "board_twin_share": _r(acc["twin"] / max(acc["ok"], 1))},
            "rotation_measure": ("full rotation angle" if not acc["axis_only"] else
                                 f"axis angle in {acc['axis_only']} of {acc['ok']} runs (the "
                                 "turn about the part's axis unobservable), full angle in "
                                 "the rest"),
            "rms_mm": _stats(acc["rms"]), "rms_reference_mm": _stats(acc["rms_ref"]),
            "registration_time_s": _stats(acc["time"]),
            "estimate_time_s": _stats(acc["time_total"])})
    all_t = [x for a in per_step for x in a["t"]]
    all_r = [x for a in per_step for x in a["r"]]
    return {"repetitions": repetitions, "steps": steps, "example_run": examples,
            "overall": {"translation_mm": _stats(all_t), "rotation_deg": _stats(all_r),
                        "registration_time_s": _stats(reg_times),
                        "model_points": _stats(n_points)},
            "table_5_5_rms_mm": [s["rms_mm"]["median"] for s in steps]}


def _assembly_model(cam, rng, points: int = scans.SCAN_POINTS) -> np.ndarray:
    """The red board with the hammered bolt, scanned at a random placement, in the board's
    frame (a pure-rotation test object that is not symmetric)."""
    bolt = scans.pose([0.043, 0.0, 0.020])
    s = scans.scan_assembly("red board", {"bolt": bolt}, rng, cam, points=points)
    inv = np.linalg.inv(s.T_frame_reference)
    return s.xyz @ inv[:3, :3].T + inv[:3, 3]


def points_kept(seed: int, progress: Callable[[str], None] = lambda s: None) -> dict:
    """Fig. 5.8: φ error of a 30° pure rotation against the share of points kept."""
    cam = scans.scanner_camera()
    rng = np.random.default_rng([seed, 8])
    try:
        progress("Fig. 5.8: scanning the assembly twice")
        a, b = _assembly_model(cam, rng), _assembly_model(cam, rng)
    finally:
        cam.close()
    voxel = REG.part_voxel(a)
    curves = []
    for a0 in INITIAL_ANGLES_DEG:
        src_full = a @ scans.pose([0, 0, 0], np.radians(a0))[:3, :3].T
        tgt_full = b @ scans.pose([0, 0, 0], np.radians(a0 + 30.0))[:3, :3].T
        errs, npts, times = [], [], []
        for f in FRACTIONS:
            progress(f"Fig. 5.8: initial angle {a0:.0f}°, {f:.0%} of the points")
            sub = np.random.default_rng([seed, 9, int(a0), int(f * 100)])
            src = src_full[sub.random(len(src_full)) < f]
            tgt = tgt_full[sub.random(len(tgt_full)) < f]
            r = REG.register(src, tgt, voxel, seed=seed)
            npts.append(len(src))
            if not r.ok:
                errs.append(None)
                times.append(_r(r.time_s))
                continue
            phi = np.degrees(REG.state_from_transform(r.T)["phi"])
            errs.append(_r(abs((phi - 30.0 + 180.0) % 360.0 - 180.0)))
            times.append(_r(r.time_s))
        curves.append({"initial_angle_deg": a0, "phi_error_deg": errs, "points": npts,
                       "time_s": times})
    return {"fractions": list(FRACTIONS), "rotation_deg": 30.0, "voxel_mm": _r(voxel * 1e3, 2),
            "curves": curves}


def flipped_bolt(seed: int, trials: int = 5, progress: Callable[[str], None] = lambda s: None
                 ) -> dict:
    """Fig. 5.9: success of ICP alone, RANSAC alone and both on the bolt turned about a
    horizontal axis through its centre (success: ≤ 2 mm and ≤ 2° of the bolt's axis)."""
    cam = scans.scanner_camera()
    rng = np.random.default_rng([seed, 10])
    try:
        progress("Fig. 5.9: scanning the bolt twice")
        src = scans.scan_part("bolt", rng, cam).xyz
        tgt0 = scans.scan_part("bolt", rng, cam).xyz
    finally:
        cam.close()
    c = tgt0.mean(0)
    out = {m: [] for m in REG.METHODS}
    for ang in FLIP_ANGLES_DEG:
        res = {m: {"success": 0, "t": [], "r": []} for m in REG.METHODS}
        for k in range(trials):
            progress(f"Fig. 5.9: {ang:.0f}° trial {k + 1}/{trials}")
            g = np.random.default_rng([seed, 11, int(ang), k])
            h = g.uniform(0, 2 * np.pi)
            axis = np.array([np.cos(h), np.sin(h), 0.0])
            R = Rotation.from_rotvec(axis * np.radians(ang)).as_matrix()
            T_true = np.eye(4)
            T_true[:3, :3] = R
            T_true[:3, 3] = c - R @ c + g.normal(0, 0.002, 3)
            tgt = tgt0 @ R.T + T_true[:3, 3]
            for m in REG.METHODS:
                r = REG.register(src, tgt, method=m, seed=seed + k, min_fitness=0.0)
                if not r.ok:
                    res[m]["t"].append(None)
                    res[m]["r"].append(None)
                    continue
                te = float(np.linalg.norm(_apply(r.T, c) - _apply(T_true, c)) * 1e3)
                re = REG.axis_error_deg(r.T, T_true, [0.0, 0.0, 1.0])
                res[m]["t"].append(te)
                res[m]["r"].append(re)
                res[m]["success"] += int(te <= SUCCESS_MM and re <= SUCCESS_DEG)
        for m in REG.METHODS:
            out[m].append({"angle_deg": ang, "success_rate": _r(res[m]["success"] / trials, 2),
                           "translation_mm": _stats(res[m]["t"]),
                           "axis_deg": _stats(res[m]["r"])})
    return {"angles_deg": list(FLIP_ANGLES_DEG), "trials": trials,
            "success": f"≤ {SUCCESS_MM} mm and ≤ {SUCCESS_DEG}° (the bolt's axis)",
            "methods": out}


def _apply(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    return np.asarray(T)[:3, :3] @ p + np.asarray(T)[:3, 3]


def evaluate_registration(seed: int = 0, progress: Callable[[str], None] = lambda s: None,
                          repetitions: int = 10, flip_trials: int = 5) -> dict:
    """All of 5.4.3's registration results (see the module docstring), as plain JSON-able data."""
    t0 = time.perf_counter()
    out = {"seed": seed,
           "six_step": six_step(seed, repetitions, progress),
           "fig_5_8_points_kept": points_kept(seed, progress),
           "fig_5_9_flipped_bolt": flipped_bolt(seed, flip_trials, progress)}
    out["wall_time_s"] = round(time.perf_counter() - t0, 1)
    return out
