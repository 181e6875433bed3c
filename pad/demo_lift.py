"""``pad demo table-lift``: chapter 2 as a graph of processes (``pad/graphs/table-lift.toml``) —
calibration, the size bias, reach demonstrations, the reach to a table pose never seen, guided
Q-learning by trials, and lifting with the learned policy — then a report from the recording:
what the learner learned and how the robot did, scored against the scene's truth (the true
handles, the true inclination), which no actor of the robot's side reads.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
from rich.table import Table

from pad import schemas as S


def lift_report(rows) -> dict:
    """Figures of one table-lifting run from its recorded messages."""
    from pad.core import table_lift as TL
    from pad.sims import table_lift as SM

    phase_at, truth_at, status, skill, policy = {}, {}, [], None, None
    for r in rows:
        if r.key not in ("pad/sim/lift/phase", "pad/truth/objects", "pad/robot/lift/status",
                         "pad/skill/lift/reach", "pad/skill/lift/policy"):
            continue
        try:
            hdr, msg = S.decode(r.payload, r.key)
        except S.SchemaError:
            continue
        if isinstance(msg, S.LiftPhase):
            phase_at[hdr.t_src] = msg
        elif isinstance(msg, S.ObjectPoses):
            truth_at[hdr.t_src] = dict(zip(msg.names, msg.pos))
        elif isinstance(msg, S.LiftStatus):
            status.append(msg)
        elif isinstance(msg, S.ReachSkill):
            skill = msg
        elif isinstance(msg, S.LiftPolicy):
            policy = msg
    out: dict = {"frames": len(phase_at)}
    if skill is not None:
        var = np.trace(skill.cov_T, axis1=1, axis2=2)
        out.update(calibration_rms_mm=round(skill.calibration_rms_m * 1e3, 2),
                   demonstrations=skill.demonstrations,
                   size_bias_error_mm=round(float(np.linalg.norm(
                       skill.bias + SM.HUMAN_WRIST_OFFSET)) * 1e3, 2),
                   reach_sigma_mm_start_end=[round(float(np.sqrt(var[0])) * 1e3, 1),
                                             round(float(np.sqrt(var[-1])) * 1e3, 1)])
    grasp = [t for t, p in phase_at.items() if p.phase == "grasp"]
    if grasp and grasp[0] in truth_at:
        m = truth_at[grasp[0]]             # the reach's end, the table still resting
        corners = np.array([m[n] for n in TL.TABLE_CORNER_MARKERS])
        F = TL.table_frame(corners)
        out["reach_error_mm"] = {arm: round(float(np.linalg.norm(
            m[f"robot_wrist_{arm}"] - F.to_world(SM.ROBOT_HANDLES_T[arm]))) * 1e3, 2)
            for arm in ("left", "right")}
    if policy is not None:
        out["policy_moves_m"] = [None if a < 0 else float(policy.moves_m[a])
                                 for a in policy.policy]
        out["trials"] = int(policy.trials)
        out["visits_per_state"] = policy.visits.sum(1).tolist()
    lift = sorted(t for t, p in phase_at.items() if p.phase == "lifting")
    tilts = [TL.table_inclination(np.array([truth_at[t][n] for n in TL.TABLE_CORNER_MARKERS]))
             for t in lift if t in truth_at]
    hand = [float(truth_at[t]["robot_wrist_left"][2]) for t in lift if t in truth_at]
    if len(tilts) > 4:
        out["lift_tilt_rms_mm"] = round(TL.tilt_rms(tilts) * 1e3, 2)
        out["lift_tilt_worst_mm"] = round(float(np.max(np.abs(tilts))) * 1e3, 1)
        out["lift_jerk_rms_m_s3"] = round(TL.jerk_rms(hand, SM.DT), 2)
    held = [s for s in status if s.held and s.phase == "lifting"]
    out["lift_frames_held"] = len(held)
    out["hold_reasons"] = sorted({s.reason for s in held})
    return out


def run_table_lift(args, console, out: Path) -> int:
    from pad.cli import run_graph
    from pad.demo import _with_params, bundled_graph
    from pad.recording import read_raw

    rrd = out / "recording.rrd"
    g = _with_params(bundled_graph("table-lift"), recorder={"out": str(rrd)},
                     lift_scene={"seed": args.seed, "realtime": args.speed == "realtime"},
                     mocap={"seed": args.seed, "mocap_markers": "truth"},
                     lift_learner={"seed": args.seed})
    console.print("[bold]pad demo table-lift[/]: ch. 2 — calibration, size bias, reach "
                  "demonstrations, reach, guided Q-learning, lifting with a human "
                  f"({'in real time' if args.speed == 'realtime' else 'as fast as possible'})")
    t0 = time.monotonic()
    summary = run_graph(g, table=console.is_terminal)
    wall = time.monotonic() - t0
    rep = lift_report(read_raw(rrd))
    t = Table(title="table lifting (ch. 2), scored against the scene's truth")
    t.add_column("figure")
    t.add_column("value")
    for k, v in rep.items():
        t.add_row(k, json.dumps(v) if not isinstance(v, str) else v)
    console.print(t)
    rejected = sum(a["rejected"] or 0 for a in summary["actors"].values())
    restarts = sum(a["restarts"] for a in summary["actors"].values())
    reach = rep.get("reach_error_mm", {})
    ok = (restarts == 0 and "policy_moves_m" in rep and "lift_tilt_rms_mm" in rep
          and bool(reach) and max(reach.values()) < 10.0)
    console.print(f"graph wall time {wall:.1f} s; rejected {rejected}, restarts {restarts}")
    console.print(f"recording: {rrd}  (open with `rerun {rrd}`; `pad rrd info {rrd}`)")
    if args.json:
        print(json.dumps({"ok": ok, **rep, "wall_s": round(wall, 2), "rejected": rejected,
                          "restarts": restarts, "recording": str(rrd)}))
    return 0 if ok else 1
