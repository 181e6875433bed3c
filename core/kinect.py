"""Arm joint angles from Kinect v1 skeleton positions (dissertation 3.3.2, 4.3.2).

The dissertation's recognizers use four angles per arm — shoulder roll and pitch, elbow roll and
yaw — taken from the OpenNI skeleton (ch. 3) and computed from joint positions for
MSRDailyActivity3D (3.4). This module computes them from positions alone, for simulated and real
skeletons alike, in a torso frame built from the skeleton itself (so they do not depend on where
the camera stands):

- torso frame: origin at the shoulder centre; ``up`` from the hip centre to the shoulder centre;
  ``lateral`` from the right shoulder to the left, made orthogonal to ``up``;
  ``forward = lateral × up`` (out of the chest).
- shoulder pitch = atan2(u·forward, −u·up) of the upper-arm direction u: 0 with the arm hanging,
  π/2 pointing forward.
- shoulder roll = asin(u·outward): the arm's sideways elevation (outward = −lateral for the right
  arm, +lateral for the left).
- elbow roll = angle between upper arm and forearm (0 = straight arm).
- elbow yaw = rotation of the arm plane (upper arm, forearm) about the upper arm, from the plane
  that contains u and ``forward`` (or ``up`` when the arm points forward); undefined for a straight
  elbow, where Kinect data gives noise too.

The order of the output is :data:`pad.schemas.ARM_ANGLES`.
"""
from __future__ import annotations

import numpy as np

HIP_CENTER, SHOULDER_CENTER = 0, 2
SHOULDER_L, ELBOW_L, WRIST_L = 4, 5, 6
SHOULDER_R, ELBOW_R, WRIST_R = 8, 9, 10


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n < 1e-9, 1.0, n)


def torso_frame(joints: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(forward, lateral, up) unit vectors, each (..., 3), from joints (..., 20, 3)."""
    up = _unit(joints[..., SHOULDER_CENTER, :] - joints[..., HIP_CENTER, :])
    lat = joints[..., SHOULDER_L, :] - joints[..., SHOULDER_R, :]
    lat = _unit(lat - np.sum(lat * up, -1, keepdims=True) * up)
    fwd = np.cross(lat, up)
    return fwd, lat, up


def _arm_angles(joints, sh, el, wr, side, fwd, lat, up):
    u = _unit(joints[..., el, :] - joints[..., sh, :])
    f = _unit(joints[..., wr, :] - joints[..., el, :])
    outward = -lat if side == "right" else lat
    uf, uu, uo = (np.sum(u * fwd, -1), np.sum(u * up, -1), np.sum(u * outward, -1))
    sh_pitch = np.arctan2(uf, -uu)
    sh_roll = np.arcsin(np.clip(uo, -1.0, 1.0))
    el_roll = np.arccos(np.clip(np.sum(u * f, -1), -1.0, 1.0))
    # reference direction orthogonal to u: forward, or up where the arm points forward
    ref = np.where((np.abs(uf) > 0.8)[..., None], up, fwd)
    ref = _unit(ref - np.sum(ref * u, -1, keepdims=True) * u)
    n = f - np.sum(f * u, -1, keepdims=True) * u
    el_yaw = np.arctan2(np.sum(np.cross(ref, n) * u, -1), np.sum(ref * n, -1))
    return sh_roll, sh_pitch, el_roll, el_yaw


def arm_angles(joints: np.ndarray) -> np.ndarray:
    """The 8 arm angles [rad] (ARM_ANGLES order) of skeletons ``joints`` (..., 20, 3) [m].

    Raises ValueError on a wrong shape or non-finite positions.
    """
    joints = np.asarray(joints, dtype=float)
    if joints.shape[-2:] != (20, 3):
        raise ValueError(f"skeleton joints must have shape (..., 20, 3), got {joints.shape}")
    if not np.isfinite(joints).all():
        raise ValueError("skeleton joints contain NaN or inf")
    fwd, lat, up = torso_frame(joints)
    left = _arm_angles(joints, SHOULDER_L, ELBOW_L, WRIST_L, "left", fwd, lat, up)
    right = _arm_angles(joints, SHOULDER_R, ELBOW_R, WRIST_R, "right", fwd, lat, up)
    return np.stack(left + right, axis=-1)


def hand_in_torso(joints: np.ndarray, side: int) -> np.ndarray:
    """(..., 3) the hand of arm ``side`` (1 right, −1 left) relative to its shoulder, in the torso
    frame (forward, lateral, up) [m].

    Measured from the shoulder in the body's own frame, the same hand path gives the same numbers
    wherever the camera is and however the person stands.
    """
    joints = np.asarray(joints, dtype=float)
    if joints.shape[-2:] != (20, 3):
        raise ValueError(f"skeleton joints must have shape (..., 20, 3), got {joints.shape}")
    sh, hand = (SHOULDER_R, WRIST_R + 1) if side == 1 else (SHOULDER_L, WRIST_L + 1)
    fwd, lat, up = torso_frame(joints)
    d = joints[..., hand, :] - joints[..., sh, :]
    return np.stack([np.sum(d * fwd, -1), np.sum(d * lat, -1), np.sum(d * up, -1)], -1)
