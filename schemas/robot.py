"""What the robot executor (ch. 6) publishes, and the emergency stop, on ``pad/robot/...`` and
``pad/control/estop``."""
from __future__ import annotations

from typing import Annotated

import numpy as np

from ._model import F, message


@message("pad.ExecutionProgress", 1)
class ExecutionProgress:
    """One event of executing a script step Σ_i: a repetition done, the step done or failed."""

    step: Annotated[int, F(doc="script step index", ge=0)]
    action: Annotated[str, F(doc="the step's action A")]
    status: Annotated[str, F(doc="'running' (a repetition done), 'done' or 'failed'")]
    repetition: Annotated[int, F(doc="repetitions of the action so far", ge=0)]
    reason: Annotated[str, F(doc="why the step failed (missed grasp, missed slot, state not "
                                 "reached, IK failure, not tracked, emergency stop), else ''")]
    state_error_mm: Annotated[float, F(unit="mm", doc="tracked state's distance from S' "
                                                      "(−1: not measured)")]
    state_error_deg: Annotated[float, F(unit="deg", doc="tracked state's rotation from S' "
                                                        "(−1: not measured)")]


@message("pad.RobotState", 1)
class RobotState:
    """The arm after each path the executor followed."""

    joints: Annotated[list[str], F(doc="joint names, the order of q")]
    q: Annotated[np.ndarray, F(unit="rad", dtype="float64", shape=(None,), finite=True,
                               doc="joint angles")]
    T_base_gripper: Annotated[np.ndarray, F(unit="m", frame="baxter base", dtype="float64",
                                            shape=(4, 4), finite=True, doc="gripper pose")]


@message("pad.EmergencyStop", 1)
class EmergencyStop:
    """Halt all motion at once: the executor stops before its next IK point and fails the step."""

    reason: Annotated[str, F(doc="who pressed it and why")]
