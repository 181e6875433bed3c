"""Ground truth of the simulated demonstration, on ``pad/truth/...`` keys.

Only simulated sensors (which observe it) and evaluation read these keys; no recognizer may
subscribe to them (a test checks every actor's subscriptions).
"""
from __future__ import annotations

from typing import Annotated

import numpy as np

from ._model import F, message


@message("pad.BodyState", 1)
class BodyState:
    """The demonstrator's true body state at the simulator's rate (100 Hz)."""

    subject: Annotated[str, F(doc="subject id")]
    side: Annotated[int, F(doc="acting arm: 1 right, -1 left", ge=-1, le=1)]
    q_right: Annotated[np.ndarray, F(unit="rad", dtype="float64", shape=(8,),
                                     doc="right arm joints (pad.core.human.ARM_JOINTS)")]
    q_left: Annotated[np.ndarray, F(unit="rad", dtype="float64", shape=(8,),
                                    doc="left arm joints, mirrored convention")]
    fingers: Annotated[np.ndarray, F(unit="rad", dtype="float64", shape=(6,),
                                     doc="acting hand: index roll/pitch/yaw, thumb roll/pitch/yaw")]
    force: Annotated[np.ndarray, F(unit="lbf", dtype="float64", shape=(4,), ge=0.0,
                                   doc="true fingertip forces thumb, index, middle, ring")]
    joints: Annotated[np.ndarray, F(unit="m", frame="world", dtype="float64", shape=(20, 3),
                                    doc="the 20 Kinect v1 joints (KINECT_JOINTS order)")]


@message("pad.ActionSegment", 1)
class ActionSegment:
    """One performed action, published when it ends: what, on what, with what, and when."""

    step: Annotated[int, F(doc="index of the step in the scenario", ge=0)]
    action: Annotated[str, F(doc="action name, e.g. 'hammering'")]
    target: Annotated[str, F(doc="object acted on (P2 in Eq. 5.7: the non-reference part)")]
    tool: Annotated[str, F(doc="tool held; '' for none")]
    part2: Annotated[str, F(doc="reference part it is assembled to; '' for none")]
    t_start: Annotated[int, F(unit="ns", doc="start, on the sensor clock", ge=0)]
    t_end: Annotated[int, F(unit="ns", doc="end, on the sensor clock", ge=0)]


@message("pad.ObjectPoses", 1)
class ObjectPoses:
    """True poses of the scene's objects (parts move as they are assembled)."""

    names: Annotated[list[str], F(doc="object names (sims.catalog)")]
    pos: Annotated[np.ndarray, F(unit="m", frame="world", dtype="float64", shape=(None, 3),
                                 doc="object base-frame origin")]
    quat: Annotated[np.ndarray, F(frame="world", dtype="float64", shape=(None, 4),
                                  doc="orientation, quaternion (x, y, z, w)")]
