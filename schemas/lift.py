"""Chapter 2's table lifting on the bus: the scene's phases, the robot's hand commands, what the
learner learned (the reach and the lift policy) and the controller's status."""
from __future__ import annotations

from typing import Annotated

import numpy as np

from ._model import F, message

LIFT_PHASES = ("calibration", "touch", "demonstration", "look", "reach", "grasp", "learning",
               "lifting", "done")


@message("pad.LiftPhase", 1)
class LiftPhase:
    """What the table-lifting scene is doing at this Vicon frame; published with the same source
    time as the frame's truth, so a subscriber pairs it with the mocap frame of that time."""

    phase: Annotated[str, F(choices=LIFT_PHASES, doc="the chapter's phase")]
    index: Annotated[int, F(ge=0, doc="demonstration, trial or frame number within the phase")]
    count: Annotated[int, F(ge=1, doc="how many of those the phase has")]
    detail: Annotated[str, F(doc="calibration: ''; touch: 'human' or 'robot'; learning: "
                                 "'trial' (act now) or 'result' (the trial's outcome)")]
    awaits_command: Annotated[bool, F(doc="the scene waits for a pad.LiftCommand for this frame")]


@message("pad.LiftCommand", 1)
class LiftCommand:
    """The robot's hands for one Vicon frame (source time = that frame's): absolute targets
    (the reach) or one vertical move of both hands (lifting)."""

    mode: Annotated[str, F(choices=("targets", "move", "hold"), doc="what to apply")]
    targets: Annotated[np.ndarray, F(unit="m", frame="robot internal RI (Baxter base)",
                                     dtype="float64", shape=(2, 3),
                                     doc="left, right gripper positions (mode 'targets')")]
    approach: Annotated[np.ndarray, F(unit="1", frame="robot internal RI", dtype="float64",
                                      shape=(3,),
                                      doc="the table's x axis in RI: the grippers approach "
                                          "along its opposite (mode 'targets')")]
    move_m: Annotated[float, F(unit="m", ge=-0.1, le=0.1,
                               doc="vertical move of both hands (mode 'move')")]
    reason: Annotated[str, F(doc="why the hands hold still (mode 'hold'), else ''")]


@message("pad.ReachSkill", 1)
class ReachSkill:
    """The imitation phase's result (2.3.3): the GMR of the human's left wrist in the table
    frame, the size bias and the calibration RE → RI (Eq. 2.1)."""

    mean_T: Annotated[np.ndarray, F(unit="m", frame="table T", dtype="float64",
                                    shape=(None, 3), doc="generalised trajectory (Eq. 2.9)")]
    cov_T: Annotated[np.ndarray, F(unit="m²", frame="table T", dtype="float64",
                                   shape=(None, 3, 3), doc="its covariances (Eq. 2.9)")]
    bias: Annotated[np.ndarray, F(unit="m", frame="table T", dtype="float64", shape=(3,),
                                  doc="robot − human wrist at the same touch (2.3.3)")]
    H: Annotated[np.ndarray, F(unit="1; m in the last column", frame="RE → RI",
                               dtype="float64", shape=(4, 4),
                               doc="homogeneous calibration (Eq. 2.1), column-vector form")]
    calibration_rms_m: Annotated[float, F(unit="m", ge=0.0, doc="Eq. 2.1's RMS residual")]
    demonstrations: Annotated[int, F(ge=1, doc="demonstrations the GMR was fitted on")]


@message("pad.LiftPolicy", 1)
class LiftPolicy:
    """The reinforcement phase's result (2.3.4): the Q-table of Eq. 2.14 and its greedy policy."""

    Q: Annotated[np.ndarray, F(unit="m", dtype="float64", shape=(None, None),
                               doc="Q(s, a): discounted inclination removed (Eq. 2.13)")]
    visits: Annotated[np.ndarray, F(dtype="int64", shape=(None, None), doc="Visit(s, a), "
                                                                              "Algorithm 1")]
    policy: Annotated[np.ndarray, F(dtype="int64", shape=(None,),
                                    doc="greedy action per state, −1 where undecided")]
    moves_m: Annotated[np.ndarray, F(unit="m", dtype="float64", shape=(None,),
                                     doc="the hand move of each action")]
    edges_m: Annotated[np.ndarray, F(unit="m", dtype="float64", shape=(None,),
                                     doc="inclination bin edges (Fig. 2.4)")]
    exploration: Annotated[str, F(choices=("guided", "random"), doc="how it explored")]
    trials: Annotated[int, F(ge=0, doc="trials learned from")]


@message("pad.LiftStatus", 1)
class LiftStatus:
    """The controller at one Vicon frame: what it saw and did, and why it held still if it did."""

    phase: Annotated[str, F(choices=LIFT_PHASES, doc="the scene's phase")]
    state: Annotated[int, F(ge=-1, doc="inclination bin (−1: not known)")]
    tilt_m: Annotated[float, F(unit="m", finite=False, doc="Z2_z − Z1_z seen (NaN: not known)")]
    move_m: Annotated[float, F(unit="m", doc="commanded vertical move")]
    held: Annotated[bool, F(doc="the hands held still on this frame")]
    reason: Annotated[str, F(doc="why it held still: which marker, what was wrong")]
