"""``pad eval table-lift``: chapter 2 measured — the reach on table poses the demonstrations never
saw, the speed of Q-learning with random and guided exploration (Fig. 2.7), and how level and
smooth each controller keeps the table while the human lifts and lowers (Fig. 2.8).

Figures: calibration residual (Eq. 2.1) and the size bias against the truth; reach error of each
hand against its true handle; trials to the optimal policy per exploration over ``runs`` learning
experiments of ``trials`` trials (median, quartiles, share of runs not there by the last trial —
counted as trials + 1 in the median); the reference optimal policy by value iteration on the MDP
estimated from separate random trials; per controller the true inclination's RMS and worst value
and the robot hand's RMS jerk over ``lift_runs`` 20 s lifts.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from pad import table_lift as P
from pad.core import table_lift as TL
from pad.sims import table_lift as scene_mod

Progress = Callable[[str], None]


def _spread(v) -> dict:
    v = np.asarray(v, float)
    return {"median": round(float(np.median(v)), 1), "q25": round(float(np.percentile(v, 25)), 1),
            "q75": round(float(np.percentile(v, 75)), 1)}


FIVE, FINE, RBF = ("5-state Q-learning (guided)", "11-state Q-learning (guided, 1 cm moves)",
                   "continuous-state RBF Q-learning (inclination, rise)")


def controllers(learned_policy, fine: TL.QLearner, continuous: TL.LinearQLearner) -> dict:
    return {"hold still (no control)": TL.TabularLiftPolicy([2] * TL.N_STATES),
            FIVE: TL.TabularLiftPolicy(learned_policy),
            FINE: TL.TabularLiftPolicy(fine.policy(), P.FINE_MOVES_M),
            RBF: TL.ContinuousLiftPolicy(continuous)}


def evaluate_table_lift(runs: int = 100, trials: int = 100, seed: int = 0,
                        out: Path | None = None, progress: Progress | None = None,
                        reach_poses: int = 20, lift_runs: int = 10, model_runs: int = 30,
                        fine_runs: int = 10, continuous_runs: int = 20) -> dict:
    say = progress or (lambda text: None)
    say("imitation phase: calibration, size bias, demonstrations, GMM/GMR")
    im = P.imitation_phase(seed)
    res: dict = {"seed": seed, "machine_note": "kinematic pybullet Baxter, Vicon model 0.7 mm",
                 "calibration_rms_mm": round(im.calibration_rms_m * 1000, 3),
                 "size_bias_m": np.round(im.bias, 4).tolist(),
                 "size_bias_error_mm": round(float(np.linalg.norm(
                     im.bias + scene_mod.HUMAN_WRIST_OFFSET)) * 1000, 2)}
    var = np.trace(im.skill.cov_T, axis1=1, axis2=2)
    res["reach_sigma_mm_start_mid_end"] = [round(float(np.sqrt(var[i])) * 1000, 1)
                                           for i in (0, len(var) // 2, -1)]

    errors, plans = {"left": [], "right": []}, []
    rng = np.random.default_rng([seed, 26])
    for k in range(reach_poses):
        say(f"reach {k + 1}/{reach_poses} (a table pose not seen in training)")
        for arm, e in P.reach_from_rest(im, scene_mod.table_pose(rng), plans).items():
            errors[arm].append(e * 1000)
    allerr = np.concatenate([errors["left"], errors["right"]])
    res["reach_error_mm"] = {arm: {"median": round(float(np.median(v)), 2),
                                   "worst": round(float(np.max(v)), 2)}
                             for arm, v in errors.items()}
    res["reach_within_1cm"] = round(float((allerr < 10.0).mean()), 3)

    say("holding the table: reach from rest, grasp")
    P.reach_from_rest(im, scene_mod.table_pose())
    lifter = P.Lifter(im.scene, im.vicon)
    say(f"reference policy: {model_runs} × {trials} random trials → MDP → value iteration")
    optimal, Qstar, counts = P.estimate_optimal_policy(lifter, seed, model_runs, trials)
    res["optimal_policy"] = [float(TL.HAND_MOVES_M[a]) for a in optimal]
    res["model_transitions"] = int(counts.sum())
    res["model_state_share"] = np.round(counts.sum(1) / counts.sum(), 3).tolist()
    res["gamma"], res["tilt_edges_m"] = P.GAMMA, list(TL.TILT_EDGES_M)

    learning: dict = {}
    curves: dict = {}
    learned_policy = None
    for exploration in ("random", "guided"):
        reached, curve = [], []
        for r in range(runs):
            if r % 10 == 0:
                say(f"{exploration} exploration: run {r + 1}/{runs}")
            learner, policies = P.learning_run(lifter, exploration, seed, r, trials)
            t = TL.trials_to_optimal(policies, optimal)
            reached.append(trials + 1 if t is None else t)
            curve.append((policies == optimal[None]).mean(1))
            if exploration == "guided" and r == 0:
                learned_policy = learner.policy()
        reached = np.array(reached)
        learning[exploration] = {**_spread(reached),
                                 "optimal_share_last_trial": round(float(
                                     np.mean([c[-1] for c in curve])), 3),
                                 "not_reached_share": round(float((reached > trials).mean()), 3),
                                 "runs": runs, "trials": trials,
                                 "per_run": reached.tolist()}
        curves[exploration] = np.array(curve)
    res["trials_to_optimal"] = learning
    res["guided_faster"] = learning["guided"]["median"] < learning["random"]["median"]
    res["learned_policy_guided_run0"] = [None if a < 0 else float(TL.HAND_MOVES_M[a])
                                         for a in learned_policy]

    say(f"finer-state variant: {fine_runs} × {trials} guided trials")
    fine = P.train_fine(lifter, seed, fine_runs, trials)
    res["fine_policy"] = [None if a < 0 else float(P.FINE_MOVES_M[a]) for a in fine.policy()]
    say(f"continuous-state variant: {continuous_runs} × {trials} ε-greedy trials")
    cont = P.train_continuous(lifter, seed, continuous_runs, trials)
    lifts, logs = {}, {}
    for name, policy in controllers(learned_policy, fine, cont).items():
        rms, worst, jerk = [], [], []
        for k in range(lift_runs):
            say(f"lifting with {name}: {k + 1}/{lift_runs}")
            heights = scene_mod.lift_trajectory(np.random.default_rng([seed, 27, k]), 20.0)
            log = P.lift_run(lifter, heights, policy)
            rms.append(TL.tilt_rms(log.tilt_true) * 1000)
            worst.append(float(np.max(np.abs(log.tilt_true))) * 1000)
            jerk.append(TL.jerk_rms(log.hand_z, scene_mod.DT))
            if k == 0:
                logs[name] = log
        lifts[name] = {"tilt_rms_mm": round(float(np.median(rms)), 2),
                       "tilt_worst_mm": round(float(np.max(worst)), 1),
                       "jerk_rms_m_s3": round(float(np.median(jerk)), 2), "runs": lift_runs}
    res["lifting"] = lifts
    res["finer_more_level"] = lifts[FINE]["tilt_rms_mm"] < lifts[FIVE]["tilt_rms_mm"]
    res["finer_smoother"] = lifts[FINE]["jerk_rms_m_s3"] < lifts[FIVE]["jerk_rms_m_s3"]
    if out is not None:
        res["png"] = [str(plot_learning(curves, learning, out / "table-lift-learning.png")),
                      str(plot_reach(im, plans, out / "table-lift-reach.png")),
                      str(plot_lifting(logs, out / "table-lift-lifting.png"))]
    return res


def markdown(res: dict) -> str:
    L = res["trials_to_optimal"]
    rows = [
        "| figure | value | dissertation / target |", "|---|---|---|",
        f"| calibration residual (Eq. 2.1) | {res['calibration_rms_mm']} mm | — |",
        f"| size bias error | {res['size_bias_error_mm']} mm | — |",
        f"| reach σ start / mid / end | {' / '.join(map(str, res['reach_sigma_mm_start_mid_end']))}"
        " mm | loose → tight (Fig. 2.5) |",
        f"| reach error left / right, median (worst) | "
        f"{res['reach_error_mm']['left']['median']} ({res['reach_error_mm']['left']['worst']}) / "
        f"{res['reach_error_mm']['right']['median']} ({res['reach_error_mm']['right']['worst']})"
        f" mm | < 10 mm |",
        f"| reaches within 1 cm | {res['reach_within_1cm']} | 1.0 |"]
    for e in ("random", "guided"):
        rows.append(f"| trials to the optimal policy, {e} | median {L[e]['median']} "
                    f"[{L[e]['q25']}, {L[e]['q75']}], not reached in {L[e]['trials']}: "
                    f"{L[e]['not_reached_share']:.0%} | "
                    f"{'> 100' if e == 'random' else '< 60'} |")
    out = "\n".join(rows) + "\n\n| controller | tilt RMS (mm) | worst tilt (mm) | hand jerk RMS " \
                            "(m/s³) |\n|---|---|---|---|\n"
    for name, f in res["lifting"].items():
        out += f"| {name} | {f['tilt_rms_mm']} | {f['tilt_worst_mm']} | {f['jerk_rms_m_s3']} |\n"
    return out


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_learning(curves: dict, learning: dict, path: Path) -> Path:
    """Fig. 2.7: the share of states whose greedy action is optimal, per trial (mean and
    quartiles over the runs), random and guided; and the distribution of trials to optimal."""
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    for ax, (name, c) in zip(axes[:2], curves.items()):
        t = np.arange(1, c.shape[1] + 1)
        ax.fill_between(t, np.percentile(c, 25, 0), np.percentile(c, 75, 0), alpha=0.3)
        ax.plot(t, c.mean(0), label="mean")
        ax.set_title(f"({'ab'[list(curves).index(name)]}) {name} exploration: median "
                     f"{learning[name]['median']} trials")
        ax.set_xlabel("trial")
        ax.set_ylabel("states with the optimal action")
        ax.set_ylim(0, 1.02)
    ax = axes[2]
    for name in curves:
        trials = learning[name]["trials"]
        ax.hist(learning[name]["per_run"], bins=np.arange(0, trials + 12, 5), alpha=0.5,
                label=name)
    ax.set_xlabel(f"trials to the optimal policy ({learning['random']['trials'] + 1} = not "
                  "reached)")
    ax.set_ylabel("runs")
    ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_reach(im: P.Imitation, plans: list, path: Path) -> Path:
    """Fig. 2.5: the demonstrations in the table frame (normalised to 100 steps), the GMR mean
    and its ±2σ band, per axis; Fig. 2.6: the reaches reproduced for table poses never seen,
    seen from above in the robot's frame, with the true handles."""
    from pad.core.gmr import normalise_length

    plt = _plt()
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.4))
    t = np.linspace(0, 1, P.REACH_STEPS)
    ax = axes[3]
    for plan, handles in plans[:8]:
        for arm, (p, _x) in plan.items():
            ax.plot(p[:, 1], p[:, 0], color="tab:blue" if arm == "left" else "tab:green", lw=0.8)
            ax.plot(handles[arm][1], handles[arm][0], "k+")
    ax.set_title("reproduced, unseen table poses (top, RI)")
    ax.set_xlabel("y [m]")
    ax.set_ylabel("x [m]")
    ax.invert_xaxis()
    ax.set_aspect("equal", adjustable="datalim")
    for j, ax in enumerate(axes[:3]):
        for d in im.demos:
            ax.plot(t, normalise_length(d, P.REACH_STEPS)[:, j], color="0.6", lw=0.7)
        m, s = im.skill.mean_T[:, j], 2 * np.sqrt(im.skill.cov_T[:, j, j])
        ax.fill_between(t, m - s, m + s, color="tab:orange", alpha=0.3)
        ax.plot(t, m, color="tab:orange")
        ax.set_title(f"human left wrist, table frame {'xyz'[j]} [m]")
        ax.set_xlabel("normalised time")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_lifting(logs: dict, path: Path) -> Path:
    """Fig. 2.8: the human's end and the robot's hand over one lift, per controller."""
    plt = _plt()
    fig, axes = plt.subplots(len(logs), 1, figsize=(10, 2.4 * len(logs)), sharex=True)
    for ax, (name, log) in zip(np.atleast_1d(axes), logs.items()):
        t = np.arange(len(log.human_z)) * scene_mod.DT
        z0 = log.hand_z[0] - log.human_z[0]
        ax.plot(t, log.human_z, label="human's end")
        ax.plot(t, np.asarray(log.hand_z) - z0, label="robot's hand")
        ax.plot(t, log.tilt_true, label="inclination Z2−Z1", color="tab:red", lw=0.8)
        ax.set_title(name)
        ax.set_ylabel("m")
        ax.legend(loc="upper right", fontsize=7)
    np.atleast_1d(axes)[-1].set_xlabel("s")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
