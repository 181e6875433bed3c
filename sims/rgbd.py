"""A simulated RGB-D camera (Kinect v1 / Xtion): pybullet's CPU renderer plus Kinect depth noise.

The scene holds the table, the catalog's objects as procedural shapes with their real sizes and
colours (cylinders for the rotationally symmetric ones, boxes otherwise), look-alike distractors for
clutter, and a sphere where the demonstrator's hand is (it occludes). Depth is turned into a
coloured point cloud in the camera frame (Kinect SDK convention: x to the sensor's left, y up, z
along the view), with the axial noise of a Kinect v1 growing with distance (Nguyen et al.):
σ_z(z) = 1.2 mm + 1.9 mm·(z − 0.4 m)² / m².

Template mode is the Lazy Susan of 3.3.1 / 4.3.1: one object alone at the turntable centre,
turned to 2 views if it is rotationally symmetric and 4 otherwise, seen from 45° above.

References
----------
C. V. Nguyen, S. Izadi, D. Lovell, "Modeling Kinect sensor noise for improved 3D reconstruction
and tracking", 3DIMPVT 2012.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet

from . import catalog
from .scenario import TABLE_HEIGHT

LAZY_SUSAN = np.array([0.5, 0.0, TABLE_HEIGHT])


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """T_world_camera (Kinect convention) of a camera at ``eye`` looking at ``target``."""
    eye, target, up = (np.asarray(v, float) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], 1)
    T[:3, 3] = eye
    return T


def template_views(name: str) -> int:
    """2 Lazy Susan views for a rotationally symmetric object, 4 otherwise (issue 3, 3.3.1)."""
    return 2 if catalog.get(name).symmetric else 4


@dataclass(frozen=True)
class DepthNoise:
    base_m: float = 0.0012
    quad_m: float = 0.0019      # [m per m²] beyond 0.4 m

    def sigma(self, z: np.ndarray) -> np.ndarray:
        return self.base_m + self.quad_m * (np.asarray(z) - 0.4) ** 2


class RGBDCamera:
    """One pybullet DIRECT world, rendered headless. Not thread-safe; one per actor."""

    def __init__(self, width: int = 320, height: int = 240, fov_v_deg: float = 43.0,
                 near: float = 0.4, far: float = 4.0, noise: DepthNoise = DepthNoise()):
        if width < 8 or height < 8:
            raise ValueError(f"image size {width}×{height} is too small")
        self.width, self.height, self.near, self.far, self.noise = width, height, near, far, noise
        self.fov_v = np.deg2rad(fov_v_deg)
        self.f = (height / 2) / np.tan(self.fov_v / 2)
        self.client = pybullet.connect(pybullet.DIRECT)
        self._proj = pybullet.computeProjectionMatrixFOV(fov_v_deg, width / height, near, far,
                                                         physicsClientId=self.client)
        self.bodies: dict[str, int] = {}
        self._add_box("table", (0.9, 1.2, 0.04), (150, 120, 90),
                      (0.55, 0.0, TABLE_HEIGHT - 0.02))
        self.hand = self._add_sphere(0.045, (230, 190, 160))
        self.place_hand(None)
        u, v = np.meshgrid(np.arange(width), np.arange(height))
        self._rays = np.stack([-(u - width / 2 + 0.5) / self.f, -(v - height / 2 + 0.5) / self.f,
                               np.ones_like(u, float)], -1).reshape(-1, 3)   # Kinect convention

    def close(self) -> None:
        pybullet.disconnect(self.client)

    # --- the scene -------------------------------------------------------------------------------
    def _add_box(self, name, size, color, pos):
        vis = pybullet.createVisualShape(pybullet.GEOM_BOX, halfExtents=[s / 2 for s in size],
                                         rgbaColor=[c / 255 for c in color] + [1],
                                         physicsClientId=self.client)
        body = pybullet.createMultiBody(0, -1, vis, basePosition=pos, physicsClientId=self.client)
        self.bodies[name] = body
        return body

    def _add_sphere(self, radius, color):
        vis = pybullet.createVisualShape(pybullet.GEOM_SPHERE, radius=radius,
                                         rgbaColor=[c / 255 for c in color] + [1],
                                         physicsClientId=self.client)
        return pybullet.createMultiBody(0, -1, vis, physicsClientId=self.client)

    def add_object(self, name: str, label: str | None = None) -> None:
        """Add catalog object ``name`` (as ``label``, for a second copy or a distractor), built
        from its primitives as one body whose base frame is the object's."""
        self.add_primitives(label or name, catalog.shapes(name))

    def add_primitives(self, label: str, primitives) -> None:
        """Add a body made of ``primitives`` (catalog Primitive, in its base frame), hidden."""
        visuals, offsets, orients = [], [], []
        for prim in primitives:
            color = [c / 255 for c in prim.color] + [1]
            if prim.kind == "box":
                vis = pybullet.createVisualShape(pybullet.GEOM_BOX,
                                                 halfExtents=[d / 2 for d in prim.dims],
                                                 rgbaColor=color, physicsClientId=self.client)
                q = [0, 0, 0, 1]
            else:
                radius, length, axis = prim.dims
                vis = pybullet.createVisualShape(pybullet.GEOM_CYLINDER, radius=radius,
                                                 length=length, rgbaColor=color,
                                                 physicsClientId=self.client)
                q = [0, np.sin(np.pi / 4), 0, np.cos(np.pi / 4)] if axis == "x" else [0, 0, 0, 1]
            visuals.append(vis)
            offsets.append(list(prim.at))
            orients.append(q)
        k = len(visuals)
        self.bodies[label] = pybullet.createMultiBody(
            0, -1, -1, linkMasses=[0] * k, linkCollisionShapeIndices=[-1] * k,
            linkVisualShapeIndices=visuals, linkPositions=offsets, linkOrientations=orients,
            linkInertialFramePositions=[[0, 0, 0]] * k,
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * k, linkParentIndices=[0] * k,
            linkJointTypes=[pybullet.JOINT_FIXED] * k, linkJointAxis=[[0, 0, 1]] * k,
            physicsClientId=self.client)
        self.hide(label)

    def place(self, label: str, pos, quat=(0, 0, 0, 1), name: str | None = None) -> None:
        """Put an object's base frame (origin at the centre of its base) at ``pos``, ``quat``."""
        pybullet.resetBasePositionAndOrientation(self.bodies[label], list(map(float, pos)),
                                                 list(map(float, quat)), physicsClientId=self.client)

    def hide(self, label: str) -> None:
        pybullet.resetBasePositionAndOrientation(self.bodies[label], [0, 0, -10], [0, 0, 0, 1],
                                                 physicsClientId=self.client)

    def place_hand(self, pos) -> None:
        p = [0, 0, -10] if pos is None else list(map(float, pos))
        pybullet.resetBasePositionAndOrientation(self.hand, p, [0, 0, 0, 1],
                                                 physicsClientId=self.client)

    # --- capturing -------------------------------------------------------------------------------
    def capture(self, T_world_camera: np.ndarray, rng: np.random.Generator
                ) -> tuple[np.ndarray, np.ndarray]:
        """(xyz (N, 3) float32 [m] camera frame, rgb (N, 3) uint8) of every pixel with a return."""
        T = np.asarray(T_world_camera, float)
        eye, z = T[:3, 3], T[:3, 2]
        view = pybullet.computeViewMatrix(eye.tolist(), (eye + z).tolist(), T[:3, 1].tolist(),
                                          physicsClientId=self.client)
        _, _, rgba, depth_buf, _ = pybullet.getCameraImage(
            self.width, self.height, view, self._proj, renderer=pybullet.ER_TINY_RENDERER,
            physicsClientId=self.client)
        d = np.asarray(depth_buf, float).reshape(-1)
        depth = self.far * self.near / (self.far - (self.far - self.near) * d)   # OpenGL → metres
        keep = d < 0.9999
        depth = depth[keep]
        depth = depth + rng.normal(0.0, 1.0, depth.shape) * self.noise.sigma(depth)
        xyz = self._rays[keep] * depth[:, None]
        rgb = np.asarray(rgba, np.uint8).reshape(-1, 4)[keep, :3]
        return xyz.astype(np.float32), rgb.copy()


def footprint(dims_xy) -> float:
    """[m] Radius of the circle around a base frame that holds a (dx, dy) footprint."""
    return 0.5 * float(np.hypot(*dims_xy))


def footprint_radius(name: str) -> float:
    """[m] :func:`footprint` of a catalog object."""
    return footprint(catalog.get(name).size[:2])


def clear_places(name: str, near, others, n: int, step: float = 0.14, gap: float = 0.01
                 ) -> list[np.ndarray]:
    """Up to ``n`` places for upright, unturned look-alike copies of ``name`` beside ``near``
    (its position [m, world]) whose footprints overlap nothing: not each other and none of
    ``others`` — (catalog name, position) of everything on the table, each taken as the circle
    that holds its footprint. The candidates are ``step`` apart along y (away from the table's
    centre line first), then along x and diagonally, nearest first. (A clutter copy placed
    blindly can swallow a small part: a nut inside a board is never seen.)"""
    near = np.asarray(near, float)
    half = np.asarray(catalog.get(name).size[:2], float) / 2 + gap
    taken = [(np.asarray(p, float)[:2], footprint_radius(o)) for o, p in others]
    side = np.sign(near[1]) or 1.0
    cands = [(0.0, side * k) for k in (1, 2, 3)] + [(0.0, -side * k) for k in (1, 2, 3)]
    cands += [(dx, dy) for dx in (-1, 1) for dy in (0, side, -side)]
    out: list[np.ndarray] = []
    for dx, dy in sorted(cands, key=lambda d: np.hypot(*d)):   # stable: y first on ties
        if len(out) == n:
            break
        p = near + [dx * step, dy * step, 0.0]
        # circle against box: the nearest point of the box to the circle's centre
        clear = all(np.linalg.norm(np.clip(q - p[:2], -half, half) - (q - p[:2])) > rq
                    for q, rq in taken)
        if clear:
            out.append(p)
            taken.append((p[:2], float(np.hypot(*half))))
    return out


def scene_camera(center_y: float = 0.0) -> np.ndarray:
    """The Kinect facing the table from the far side, 45° down (4.2.1: object recognition mode),
    centred on the work area at ``center_y`` [m] (the acting hand's side of the table)."""
    return look_at([1.1, center_y, TABLE_HEIGHT + 0.6], [0.45, center_y, TABLE_HEIGHT])


def lazy_susan_camera(distance: float = 0.6) -> np.ndarray:
    """The Kinect 45° above the Lazy Susan (3.3.1 template extraction)."""
    d = distance / np.sqrt(2)
    return look_at(LAZY_SUSAN + [d, 0.0, d], LAZY_SUSAN + [0, 0, 0.05])
