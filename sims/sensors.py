"""What each simulated device reports, given the truth: pure, seeded, vectorised over frames.

Each model states its rate and error figures as class attributes, and a test checks that the
noise it produces matches them within 10 %.

- Kinect v1 skeleton, 20 Hz: the 20 joints in the camera frame with tracker jitter, occasional
  lost frames (the tracker repeats its last estimate and flags the joints untracked); the arm
  angles are computed from the noisy positions exactly as for real recordings
  (:func:`pad.core.kinect.arm_angles`).
- Vicon glove, 100 Hz: index, thumb and wrist roll/pitch/yaw. Each is measured from a rigid
  cluster of markers; 0.7 mm marker noise over a 20 mm marker baseline gives an angle noise of
  0.7 / 20 = 0.035 rad (dissertation 4.2.1).
- FlexiForce, 4 fingertips, 100 Hz: 0–1 lbf range (saturates), noise, and samples lost by the
  XBee link (flagged invalid, reported as 0).
- Vicon mocap, 10 fps (dissertation 2.3): named markers with 0.7 mm noise; an occluded marker is
  flagged invisible and keeps its last position.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pad.core.kinect import arm_angles


def camera_pose(distance: float = 2.3, height: float = 1.0) -> np.ndarray:
    """T_world_camera of a Kinect facing the demonstrator horizontally from ``distance`` [m].

    Camera frame as the Kinect SDK's skeleton space: x to the sensor's left, y up, z along the
    viewing direction (right-handed). The demonstrator stands at the world origin facing +x.
    """
    T = np.eye(4)
    T[:3, 0] = [0.0, -1.0, 0.0]    # camera x (sensor's left) = world -y
    T[:3, 1] = [0.0, 0.0, 1.0]     # camera y = world up
    T[:3, 2] = [-1.0, 0.0, 0.0]    # camera z looks back at the demonstrator
    T[:3, 3] = [distance, 0.0, height]
    return T


def world_to_camera(points_w: np.ndarray, T_world_camera: np.ndarray) -> np.ndarray:
    R, t = T_world_camera[:3, :3], T_world_camera[:3, 3]
    return (points_w - t) @ R


@dataclass(frozen=True)
class KinectModel:
    rate_hz: float = 20.0
    jitter_m: float = 0.008       # per-coordinate std of the tracker's joint jitter [m]
    lost_frame_p: float = 0.01    # probability that a frame is lost (last estimate repeated)

    def observe(self, joints_w: np.ndarray, T_world_camera: np.ndarray, rng: np.random.Generator,
                last: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(joints (…, 20, 3) camera frame float32, tracked (…, 20) bool, arm angles (…, 8)).

        Frames are along the leading axis; a lost frame repeats the previous one (or ``last``).
        """
        cam = world_to_camera(np.asarray(joints_w, float), T_world_camera)
        noisy = cam + rng.normal(0.0, self.jitter_m, cam.shape)
        lost = rng.random(noisy.shape[:-2]) < self.lost_frame_p
        tracked = np.broadcast_to(~lost[..., None], noisy.shape[:-1]).copy()
        if noisy.ndim == 3:
            for i in np.flatnonzero(lost):
                noisy[i] = noisy[i - 1] if i > 0 else (noisy[i] if last is None else last)
        elif lost and last is not None:
            noisy = last.copy()
        joints = noisy.astype(np.float32)
        return joints, tracked, arm_angles(joints).astype(np.float32)


@dataclass(frozen=True)
class GloveModel:
    rate_hz: float = 100.0
    marker_noise_m: float = 0.0007   # Vicon marker noise (dissertation 2.3 / 4.2.1)
    marker_baseline_m: float = 0.02  # spacing of the markers that define each joint's frame

    @property
    def angle_noise_rad(self) -> float:
        return self.marker_noise_m / self.marker_baseline_m

    def observe(self, fingers: np.ndarray, q_arm: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Glove angles (…, 3, 3) float32: rows index, thumb, wrist; columns roll, pitch, yaw."""
        fingers, q_arm = np.asarray(fingers, float), np.asarray(q_arm, float)
        wrist = np.stack([q_arm[..., 7], q_arm[..., 5], q_arm[..., 6]], -1)
        true = np.stack([fingers[..., 0:3], fingers[..., 3:6], wrist], -2)
        return (true + rng.normal(0.0, self.angle_noise_rad, true.shape)).astype(np.float32)


@dataclass(frozen=True)
class ForceModel:
    rate_hz: float = 100.0
    full_scale_lbf: float = 1.0    # FlexiForce A201 range 0-1 lb: saturates there
    noise_lbf: float = 0.01        # std of the read-out noise [lbf]
    drop_p: float = 0.02           # probability an XBee sample is lost

    def observe(self, force: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """(force (…, 4) float32 [lbf] in [0, 1], valid (…, 4) bool)."""
        f = np.asarray(force, float)
        noisy = np.clip(f + rng.normal(0.0, self.noise_lbf, f.shape), 0.0, self.full_scale_lbf)
        valid = rng.random(f.shape[:-1] + (1,)) >= self.drop_p   # the whole 4-channel packet
        valid = np.broadcast_to(valid, f.shape).copy()
        return np.where(valid, noisy, 0.0).astype(np.float32), valid


@dataclass(frozen=True)
class MocapModel:
    rate_hz: float = 10.0         # the dissertation's Vicon setting (2.3)
    noise_m: float = 0.0007       # marker tolerance of the Vicon MX system
    occlusion_p: float = 0.01     # probability that a marker is hidden in a frame

    def observe(self, points: np.ndarray, rng: np.random.Generator,
                last: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(positions (N, 3) float32 [m] world, visible (N,) bool) of one frame of markers."""
        p = np.asarray(points, float)
        noisy = p + rng.normal(0.0, self.noise_m, p.shape)
        visible = rng.random(len(p)) >= self.occlusion_p
        if last is not None:
            noisy[~visible] = last[~visible]
        return noisy.astype(np.float32), visible
