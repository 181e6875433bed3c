"""What the demonstration's sensors publish (dissertation 2.3, 3.2.1, 4.2.1, 5.2.1, 6.1).

A live device replaces a simulated one by publishing the same schema on the same key (README,
"Writing a live sensor"). Quaternions are always (x, y, z, w), scipy's order.
"""
from __future__ import annotations

from typing import Annotated

import numpy as np

from ._model import F, message

#: Kinect SDK v1 joint order of :class:`SkeletonFrame.joints`.
KINECT_JOINTS = (
    "hip_center", "spine", "shoulder_center", "head",
    "shoulder_left", "elbow_left", "wrist_left", "hand_left",
    "shoulder_right", "elbow_right", "wrist_right", "hand_right",
    "hip_left", "knee_left", "ankle_left", "foot_left",
    "hip_right", "knee_right", "ankle_right", "foot_right",
)

#: Order of :class:`SkeletonFrame.arm_angles` (the four angles per arm of dissertation 3.3.2 / 4.3.2).
ARM_ANGLES = (
    "left_shoulder_roll", "left_shoulder_pitch", "left_elbow_roll", "left_elbow_yaw",
    "right_shoulder_roll", "right_shoulder_pitch", "right_elbow_roll", "right_elbow_yaw",
)

#: Rows of :class:`GloveFrame.angles`; columns are roll, pitch, yaw.
GLOVE_JOINTS = ("index", "thumb", "wrist")

#: Order of :class:`ForceFrame.force` (FlexiForce on every finger but the little one, 4.2.1).
FORCE_FINGERS = ("thumb", "index", "middle", "ring")


@message("pad.SkeletonFrame", 1)
class SkeletonFrame:
    """One Kinect v1 skeleton frame (20 joints), as the OpenNI / Kinect SDK tracker gives it."""

    joints: Annotated[np.ndarray, F(unit="m", frame="camera", dtype="float32", shape=(20, 3),
                                    doc="joint positions in KINECT_JOINTS order; Kinect SDK "
                                        "skeleton space: x to the sensor's left, y up, z away "
                                        "from the sensor")]
    tracked: Annotated[np.ndarray, F(dtype="bool", shape=(20,),
                                     doc="False where the tracker lost the joint (its position is "
                                         "then the last estimate)")]
    arm_angles: Annotated[np.ndarray | None, F(unit="rad", dtype="float32", shape=(8,),
                                               doc="ARM_ANGLES; None when the source sends "
                                                   "positions only (PAD then computes them)")]


@message("pad.GloveFrame", 1)
class GloveFrame:
    """Finger and wrist joint angles from the Vicon-tracked glove (4.2.1), 100 Hz."""

    angles: Annotated[np.ndarray, F(unit="rad", dtype="float32", shape=(3, 3),
                                    doc="rows GLOVE_JOINTS, columns roll, pitch, yaw")]


@message("pad.ForceFrame", 1)
class ForceFrame:
    """Fingertip forces from four FlexiForce sensors sampled by an XBee module (4.2.1)."""

    force: Annotated[np.ndarray, F(unit="lbf", dtype="float32", shape=(4,), ge=0.0, le=1.0,
                                   doc="FORCE_FINGERS order; the sensor saturates at 1 lbf")]
    valid: Annotated[np.ndarray, F(dtype="bool", shape=(4,),
                                   doc="False where the wireless sample was lost (force is 0 then)")]


@message("pad.PointCloud", 1)
class PointCloud:
    """A coloured point cloud from the RGB-D camera (Kinect / Xtion)."""

    xyz: Annotated[np.ndarray, F(unit="m", frame="camera", dtype="float32", shape=(None, 3),
                                 doc="point positions")]
    rgb: Annotated[np.ndarray, F(dtype="uint8", shape=(None, 3), doc="colour per point, 0-255")]
    T_world_camera: Annotated[np.ndarray, F(unit="m", frame="world←camera", dtype="float64",
                                            shape=(4, 4), doc="camera pose in the world")]
    mode: Annotated[str, F(doc="'template': object alone on the Lazy Susan; 'scene': task scene",
                           choices=("template", "scene"))]
    view: Annotated[int, F(doc="Lazy Susan view index in template mode, 0 in scene mode", ge=0)]
    label: Annotated[str, F(doc="template mode: the object the operator put on the Lazy Susan; "
                                "'' in scene mode")] = ""


@message("pad.MarkerPoses", 1)
class MarkerPoses:
    """AR markers (ALVAR, 2 cm) tracked by the Xtion camera (6.1); only markers seen are listed."""

    ids: Annotated[np.ndarray, F(dtype="int32", shape=(None,), doc="marker ids")]
    pos: Annotated[np.ndarray, F(unit="m", frame="camera", dtype="float64", shape=(None, 3),
                                 doc="marker origin")]
    quat: Annotated[np.ndarray, F(frame="camera", dtype="float64", shape=(None, 4),
                                  doc="marker orientation, quaternion (x, y, z, w)")]


@message("pad.MocapFrame", 1)
class MocapFrame:
    """Vicon rigid bodies and markers for the table-lifting task (2.3), 10 fps, 0.7 mm."""

    names: Annotated[list[str], F(doc="marker / rigid-body names, one per row of pos")]
    pos: Annotated[np.ndarray, F(unit="m", frame="world", dtype="float32", shape=(None, 3),
                                 finite=False, doc="positions (NaN allowed for a lost marker)")]
    visible: Annotated[np.ndarray, F(dtype="bool", shape=(None,),
                                     doc="False where the marker was occluded")]
