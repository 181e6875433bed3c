"""``pad eval execution`` (6.3, Table 6.1): the four scripts of the four-step task — insert the bolt,
hammer it, insert the screw, screwdrive it — each run ``runs`` times on the simulated Baxter under
the AR-marker noise of 6.1.3 (1 cm / 5° per frame) and a fresh calibration; and, if given, a
whole script file (the demo's six steps) run ``runs`` times from the start.

A run succeeds when the *true* state after it (the world's, not the robot's belief) is within
5 mm / 10° of the script's (about the part's axis only where the script leaves that turn open).
Also counted: runs the robot believed done but were not ("claimed"), repetitions per run, the
true state error of the worst part after the run, and
each failure's class (missed grasp, missed slot, state not reached, IK failure, not tracked).
"""
from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Callable

import numpy as np

from pad.core.execution import STATE_TOL_DEG, STATE_TOL_M, Options, state_error
from pad.core.script import SkillScript, SkillStep
from pad.execution import classify, learn_skills, run_script
from pad.sims import robot_tasks as RT

Progress = Callable[[str], None]
DISSERTATION = {"inserting the bolt": 0.7, "hammering the bolt": 0.9,
                "inserting the screw": 0.8, "screwdriving the screw": 0.6}


def four_step_scripts() -> list[tuple[str, SkillScript, list[tuple[str, str]]]]:
    """(name, one-step script, the steps done before it) for Σ1…Σ4 of 6.3.1, with the states
    of Table 5.4 (steps 1, 2, 5 and 6)."""
    S1 = RT.seated_pose("bolt", "inserting")
    S2 = S1.copy()
    S2[2, 3] = 0.02
    S3 = RT.seated_pose("screw", "inserting")
    S4 = S3.copy()
    S4[2, 3] = 0.025
    amb = ["phi"]   # the screw's turn; the square bolt's is part of its state (5.4.3)
    steps = [("inserting the bolt", SkillStep(0, "inserting", None, "bolt", "red board", S1),
              []),
             ("hammering the bolt", SkillStep(1, "hammering", "hammer", "bolt", "red board", S2),
              [("inserting", "bolt")]),
             ("inserting the screw", SkillStep(2, "inserting", None, "screw", "red board", S3,
                                               ambiguous=amb),
              [("inserting", "bolt"), ("hammering", "bolt")]),
             ("screwdriving the screw", SkillStep(3, "screwing", "screwdriver", "screw",
                                                  "red board", S4, ambiguous=amb),
              [("inserting", "bolt"), ("hammering", "bolt"), ("inserting", "screw")])]
    return [(n, SkillScript([s]), done) for n, s, done in steps]


def six_step_script() -> SkillScript:
    """The six-step task of Table 5.4 with its true states (the script a perfect demonstration
    would compile): the bolt inserted, hammered, wrenched 30°, the nut aligned on it, the screw
    inserted and screwed."""
    S1 = RT.seated_pose("bolt", "inserting")
    S2 = S1.copy()
    S2[2, 3] = 0.02
    S3 = S2 @ RT.T([0, 0, 0], RT._yaw(np.deg2rad(RT.WRENCH_TURN_DEG)))
    S4 = RT.seated_pose("nut", "aligning")
    S5 = RT.seated_pose("screw", "inserting")
    S6 = S5.copy()
    S6[2, 3] = 0.025
    amb = ["phi"]   # the nut's and the screw's turn; the square bolt's is observed
    return SkillScript([
        SkillStep(0, "inserting", None, "bolt", "red board", S1),
        SkillStep(1, "hammering", "hammer", "bolt", "red board", S2),
        SkillStep(2, "wrenching", "wrench", "bolt", "red board", S3),
        SkillStep(3, "aligning", None, "nut", "red board", S4, ambiguous=amb),
        SkillStep(4, "inserting", None, "screw", "red board", S5, ambiguous=amb),
        SkillStep(5, "screwing", "screwdriver", "screw", "red board", S6, ambiguous=amb)],
        {"written_by": "pad eval execution: Table 5.4 with its true states"})


def true_state_ok(final: dict, step: SkillStep) -> tuple[bool, float, float]:
    T_ref, T_part = final[step.part2], final[step.part1]
    S_true = np.linalg.inv(T_ref) @ T_part
    dt, dr = state_error(S_true, step.T, bool(step.ambiguous))
    return dt <= STATE_TOL_M and dr <= STATE_TOL_DEG, dt, dr


CONFIGS = {"open loop": Options(), "closed loop": Options(closed_loop=True),
           "closed loop + contact": Options(closed_loop=True, contact=True)}


def _runs(script: SkillScript, done, skills, runs: int, seed: int, name: str,
          progress: Progress | None, options: Options = Options()) -> dict:
    ok = claimed = 0
    reps, fails, errs = [], Counter(), []
    cal_err, motion, wall = [], 0.0, 0.0
    for k in range(runs):
        if progress:
            progress(f"{name}: run {k + 1}/{runs}")
        r = run_script(script, skills, seed * 1000 + k, done, options=options)
        cal_err.append(r["calibration"].error_m * 1000)
        motion += r["motion_s"]
        wall += r["execution_wall_s"]
        results = r["steps"]
        robot_ok = len(results) == len(script.steps) and all(x.ok for x in results)
        # each part's last step says where it must end up (earlier states are superseded)
        last = {st.part1: st for st in script.steps if st.T is not None}
        truth = [true_state_ok(r["final"], st) for st in last.values()] if robot_ok else []
        success = robot_ok and all(t[0] for t in truth)
        ok += success
        claimed += robot_ok and not success
        reps.append(sum(x.repetitions for x in results))
        if truth:   # the worst of the script's parts
            errs.append((max(t[1] for t in truth) * 1000, max(t[2] for t in truth)))
        if not robot_ok:
            bad = next(x for x in results if not x.ok)
            fails[classify(bad.reason)] += 1
        elif not success:
            fails["believed reached, not reached"] += 1
    e = np.array(errs) if errs else np.zeros((0, 2))
    return {"runs": runs, "success": ok, "success_rate": round(ok / runs, 3),
            "claimed_but_wrong": claimed, "failures": dict(fails),
            "repetitions_median": float(np.median(reps)),
            "true_state_error_mm_median": round(float(np.median(e[:, 0])), 2) if len(e) else None,
            "true_state_error_deg_median": round(float(np.median(e[:, 1])), 2) if len(e) else None,
            "calibration_error_mm_median": round(float(np.median(cal_err)), 2),
            "motion_s": round(motion, 1), "execution_wall_s": round(wall, 1),
            "real_time_factor": round(motion / wall, 1) if wall > 0 else None}


def ik_accuracy(seed: int, n: int = 30) -> dict:
    """The arm's IK (:meth:`pad.sims.baxter.BaxterWorld.ik`) on ``n`` random overhead poses over
    the table, against one call of pybullet's IK with its defaults (20 iterations) from the
    neutral pose: position error [mm], rotation error [deg], time per pose [ms]."""
    import time

    import pybullet as pb
    from scipy.spatial.transform import Rotation

    from pad.sims.baxter import NEUTRAL, TABLE_TOP_Z, BaxterWorld

    rng = np.random.default_rng([seed, 71])
    goals = [RT.T([rng.uniform(0.55, 0.85), rng.uniform(0.0, 0.4),
                   TABLE_TOP_Z + rng.uniform(0.03, 0.3)],
                  Rotation.from_euler("z", rng.uniform(-1, 1)).as_matrix() @ RT.R_DOWN)
             for _ in range(n)]
    with BaxterWorld({}) as w:
        t0 = time.perf_counter()
        ours = [w.ik(G) for G in goals]
        ms = (time.perf_counter() - t0) / n * 1000
        default = []
        for G in goals:
            w.set_q(np.array(NEUTRAL))
            sol = pb.calculateInverseKinematics(
                w.robot, w.ee, G[:3, 3].tolist(),
                Rotation.from_matrix(G[:3, :3]).as_quat().tolist(), physicsClientId=w.client)
            q = dict(zip(w.movable, sol))
            w.set_q([q[j] for j in w.joints])
            default.append(float(np.linalg.norm(w.gripper_pose()[:3, 3] - G[:3, 3]) * 1000))
    return {"poses": n, "reached": int(sum(r.ok for r in ours)),
            "worst_mm": round(max(r.pos_error_m for r in ours) * 1000, 3),
            "worst_deg": round(max(r.rot_error_deg for r in ours), 2), "ms_per_pose": round(ms, 1),
            "pybullet_default_median_mm": round(float(np.median(default)), 1),
            "pybullet_default_worst_mm": round(max(default), 1)}


def evaluate_execution(runs: int, seed: int, script_file: str | None = None,
                       progress: Progress | None = None, out: Path | None = None,
                       configs: tuple[str, ...] = tuple(CONFIGS)) -> dict:
    """Every script ``runs`` times under each option set of :data:`CONFIGS` (the same seeds:
    the same tables, tracker noise and calibrations for each)."""
    if progress:
        progress("learning the basic actions (scaffolding demonstrations, GMM/GMR)")
    skills = learn_skills(seed)
    script = None
    if script_file:
        from pad.core.script import read

        script = read(script_file)
    res = {"runs": runs, "seed": seed, "configs": {}, "ik": ik_accuracy(seed),
           "tolerance": {"mm": STATE_TOL_M * 1000, "deg": STATE_TOL_DEG}}
    for cname in configs:
        opt = CONFIGS[cname]
        table = {}
        for name, sc, done in four_step_scripts():
            table[name] = _runs(sc, done, skills, runs, seed, f"{cname}: {name}", progress, opt)
            table[name]["dissertation"] = DISSERTATION[name]
        c = {"scripts": table, "options": {"closed_loop": opt.closed_loop,
                                           "contact": opt.contact}}
        c["six_step_truth"] = _runs(six_step_script(), [], skills, runs, seed,
                                    f"{cname}: the six-step task (true script)", progress, opt)
        if script is not None:
            c["script_file"] = {"file": script_file, **_runs(script, [], skills, runs, seed,
                                                             f"{cname}: {Path(script_file).name}",
                                                             progress, opt)}
        res["configs"][cname] = c
    if out is not None:
        res["png"] = [str(_plot_skill(skills["hammering:bolt"], out / "execution-hammering.png"))]
    return res


def _plot_skill(skill, path: Path) -> Path:
    """Figs. 6.10/6.11: the hammering demonstrations, GMM and GMR (gripper pose relative to the
    bolt: x, y, z [m], roll, pitch, yaw [rad] away from the overhead grasp)."""
    from .gmr import plot

    return plot(skill.model, "hammering: gripper relative to the bolt (Figs. 6.10, 6.11)", path,
                ("x", "y", "z", "roll", "pitch", "yaw"))


def markdown(res: dict) -> str:
    ik = res["ik"]
    head = (f"IK on {ik['poses']} random overhead poses: {ik['reached']} reached, worst "
            f"{ik['worst_mm']} mm / {ik['worst_deg']}°, {ik['ms_per_pose']} ms a pose; pybullet's "
            f"default IK: {ik['pybullet_default_median_mm']} mm median, "
            f"{ik['pybullet_default_worst_mm']} mm worst")
    return head + "\n\n" + "\n\n".join(f"**{name}**\n\n" + _markdown(c)
                                         for name, c in res["configs"].items())


def _markdown(res: dict) -> str:
    rows = []
    for name, r in res["scripts"].items():
        rows.append(f"| {name} | {r['success']}/{r['runs']} ({r['success_rate']:.2f}) | "
                    f"{r['dissertation']} | {r['repetitions_median']:g} | "
                    f"{r['true_state_error_mm_median']} mm / {r['true_state_error_deg_median']}° | "
                    f"{', '.join(f'{k} {v}' for k, v in r['failures'].items()) or '—'} |")
    extra = []
    if "six_step_truth" in res:
        extra.append(("six-step task, true script (all steps)", res["six_step_truth"]))
    if "script_file" in res:
        extra.append((f"{Path(res['script_file']['file']).name} (all steps)", res["script_file"]))
    for label, r in extra:
        rows.append(f"| {label} | {r['success']}/{r['runs']} "
                    f"({r['success_rate']:.2f}) | — | {r['repetitions_median']:g} | "
                    f"{r['true_state_error_mm_median']} mm / {r['true_state_error_deg_median']}° "
                    f"| {', '.join(f'{k} {v}' for k, v in r['failures'].items()) or '—'} |")
    return ("| script | success | dissertation (Table 6.1) | repetitions (median) | true state "
            "error (median) | failures |\n|---|---|---|---|---|---|\n" + "\n".join(rows))
