"""The AR-marker tracker of ch. 6 (ALVAR on the Xtion): where the markers are, and what it sees.

Each part and tool carries 2 cm markers (dissertation 6.1.3): one on top of a part that does not
rotate much; two, on opposite sides and with different ids, on parts that turn (bolt, nut, screw),
so one of them faces the camera whatever the turn. The tracker reports a marker's pose in the
camera frame with the error the dissertation measured against Vicon (about 1 cm and 5° on average),
and loses a marker that faces away, that the hand covers, or at random.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from . import catalog

ROTATING = ("bolt", "nut", "screw")


@dataclass(frozen=True)
class Marker:
    id: int
    obj: str
    T_obj_marker: np.ndarray   # (4, 4): marker frame in the object's base frame; marker z = normal


def _T(R: np.ndarray, p) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def marker_layout(names: tuple[str, ...]) -> list[Marker]:
    """The markers on the objects ``names`` (ids by object order: 10·k, 10·k + 1)."""
    out = []
    for k, name in enumerate(names):
        sx, sy, sz = catalog.get(name).size
        if name in ROTATING:   # on opposite sides, facing ±x, at mid height
            for j, sign in enumerate((1.0, -1.0)):
                R = Rotation.from_euler("y", sign * 90, degrees=True).as_matrix()
                out.append(Marker(10 * k + j, name, _T(R, [sign * sx / 2, 0.0, sz / 2])))
        else:                  # on top, facing up
            out.append(Marker(10 * k, name, _T(np.eye(3), [0.0, 0.0, sz])))
    return out


def xtion_pose(distance: float = 0.75, height: float = 1.45, x_table: float = 0.45) -> np.ndarray:
    """T_world_camera of the Xtion looking down at the work area at about 45°."""
    eye = np.array([x_table + distance, 0.0, height])
    target = np.array([x_table, 0.0, 0.9])
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return _T(np.stack([x, y, z], 1), eye)


@dataclass(frozen=True)
class MarkerModel:
    rate_hz: float = 25.0
    mean_pos_error_m: float = 0.01      # dissertation 6.1.3: within 1.0 cm on average
    mean_rot_error_deg: float = 5.0     # and within 5°
    dropout_p: float = 0.02             # lost at random (lighting, blur)
    occlusion_radius_m: float = 0.06    # a hand closer than this to a marker hides it
    max_view_angle_deg: float = 70.0    # beyond this from the viewing direction, not detected

    @property
    def pos_sigma(self) -> float:
        # the mean of |N3(0, σ)| is σ·sqrt(8/π)
        return self.mean_pos_error_m / np.sqrt(8 / np.pi)

    @property
    def rot_sigma_rad(self) -> float:
        return np.deg2rad(self.mean_rot_error_deg) / np.sqrt(8 / np.pi)

    def observe(self, markers: list[Marker], names: list[str], pos: np.ndarray, quat: np.ndarray,
                hands: np.ndarray, T_world_camera: np.ndarray, rng: np.random.Generator
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ids (M,), positions (M, 3) [m], quaternions (M, 4) x y z w) in the camera frame, for
        the markers seen; ``hands`` (H, 3) are the hand positions in the world."""
        T_cw = np.linalg.inv(T_world_camera)
        index = {n: i for i, n in enumerate(names)}
        ids, ps, qs = [], [], []
        for m in markers:
            i = index.get(m.obj)
            if i is None:
                continue
            T_wm = _T(Rotation.from_quat(quat[i]).as_matrix(), pos[i]) @ m.T_obj_marker
            to_cam = T_world_camera[:3, 3] - T_wm[:3, 3]
            cos = T_wm[:3, 2] @ to_cam / np.linalg.norm(to_cam)
            if cos < np.cos(np.deg2rad(self.max_view_angle_deg)):
                continue
            if len(hands) and np.min(np.linalg.norm(hands - T_wm[:3, 3], axis=1)) < self.occlusion_radius_m:
                continue
            if rng.random() < self.dropout_p:
                continue
            T_cm = T_cw @ T_wm
            noise_R = Rotation.from_rotvec(rng.normal(0.0, self.rot_sigma_rad, 3))
            ids.append(m.id)
            ps.append(T_cm[:3, 3] + rng.normal(0.0, self.pos_sigma, 3))
            qs.append((noise_R * Rotation.from_matrix(T_cm[:3, :3])).as_quat())
        return (np.array(ids, np.int32), np.array(ps, float).reshape(-1, 3),
                np.array(qs, float).reshape(-1, 4))
