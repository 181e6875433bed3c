"""Simulated Lazy Susan scans: the 3D models of parts and of assembled parts (3.3.1, 5.3.1).

A scan is what 3.3.1's model building does: the object stands on the Lazy Susan, the turntable is
turned through ``views`` known angles while the sensor looks from 45° above, and each view's
points above the turntable (distant points cut, the plane found, the points above it kept: 4.3.1)
are mapped into the turntable's marker frame (Fig. 5.2, "the coordinate of the 3D model of each
part is defined by the marker frame on the lazy Susan", 6.4) and merged, then voxel-filtered to
about ``points`` points (the fusion a scanner does).

The sensor is :class:`pad.sims.rgbd.RGBDCamera` with its Kinect depth noise unchanged;
:func:`scanner_camera` only narrows the field of view and raises the resolution, as the
dissertation's 3D scanner saw small parts closer up than the scene Kinect.

:func:`scan_part` scans one part placed at the turntable centre, so its model is in its own frame
(origin at the centre of its base, z up). :func:`scan_assembly` scans the reference part at a
random pose on the turntable with the attached parts at their relative poses, so the cloud comes in
a frame registration has to find; the true placement travels separately, for evaluation only.
:func:`step_truths` gives those relative poses from a rendered :func:`pad.sims.scenario.pad_task`
timeline.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pad.core import pointcloud as pc

from . import catalog
from . import rgbd
from .scenario import Step, Timeline

__all__ = ["Scan", "StepTruth", "scanner_camera", "scan_part", "scan_assembly", "step_truths",
           "template_captures",
           "pose", "turntable_pose"]

SCAN_DISTANCE = 0.55   # [m] sensor to the turntable centre
SCAN_VIEWS = 6
SCAN_POINTS = 3000     # a part model
MIN_HEIGHT = 0.002     # [m] points kept above the turntable plane (≈ 1.6 σ of the depth noise
                       # at 0.55 m; the per-view cluster filter removes the noise that clears it)
TURNTABLE_RADIUS = 0.2 # [m] the Lazy Susan's top: points beyond it are not the object
FUSE_VOXEL = 0.001     # [m] an assembled model (points=None): fused at 1 mm, so small parts in it
                       # keep the density of their own models


@dataclass(frozen=True)
class Scan:
    """A merged scan: ``xyz`` (N, 3) [m] and ``rgb`` (N, 3) uint8 in the turntable marker frame.

    ``T_frame_reference`` is the true pose of the (reference) part in that frame — truth, for
    evaluation only; an estimator must not read it.
    """

    xyz: np.ndarray
    rgb: np.ndarray
    T_frame_reference: np.ndarray


@dataclass(frozen=True)
class StepTruth:
    """The truth after one step of a scenario: the part moved (``part``) and the reference part
    (``reference``), the part's pose in the reference's frame, and every part assembled so far."""

    step: int
    action: str
    part: str
    reference: str
    T_ref_part: np.ndarray                 # 4×4
    attached: dict[str, np.ndarray]        # name → 4×4 in the reference's frame


def scanner_camera(width: int = 640, height: int = 480, fov_v_deg: float = 30.0
                   ) -> rgbd.RGBDCamera:
    """The RGB-D camera used as a 3D scanner (Kinect noise, a narrower view)."""
    return rgbd.RGBDCamera(width, height, fov_v_deg=fov_v_deg)


def pose(pos, yaw: float = 0.0) -> np.ndarray:
    """4×4 of a translation ``pos`` and a turn ``yaw`` [rad] about z."""
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:3, 3] = pos
    return T


def turntable_pose(angle: float) -> np.ndarray:
    """T_world_turntable: the Lazy Susan's marker frame turned by ``angle``."""
    return pose(rgbd.LAZY_SUSAN, angle)


def _quat(R: np.ndarray) -> list[float]:
    from scipy.spatial.transform import Rotation
    return Rotation.from_matrix(R).as_quat().tolist()   # x, y, z, w (pybullet's order)


def _ensure(camera: rgbd.RGBDCamera, name: str) -> None:
    if name not in camera.bodies:
        camera.add_object(name)


def _capture_merged(camera: rgbd.RGBDCamera, bodies: dict[str, np.ndarray], views: int,
                    rng: np.random.Generator, points: int | None, distance: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Place each body (T in the turntable frame), turn the table through ``views`` angles,
    extract the points above the turntable, and merge them in the turntable frame."""
    if views < 1:
        raise ValueError(f"a scan needs at least one view, got {views}")
    T_wc = rgbd.lazy_susan_camera(distance)
    # per-view noise filter: Euclidean clusters at 2.5 pixel footprints; the depth noise that
    # clears the plane cut is scattered, the object's surface is dense
    eps = 2.5 * distance / camera.f
    xyz_all, rgb_all = [], []
    for name in bodies:
        _ensure(camera, name)
    try:
        for k in range(views):
            T_wt = turntable_pose(2 * np.pi * k / views)
            for name, T_tb in bodies.items():
                T_wb = T_wt @ T_tb
                camera.place(name, T_wb[:3, 3], _quat(T_wb[:3, :3]))
            xyz, rgb = camera.capture(T_wc, rng)
            obj, col, _ = pc.extract_above_plane(xyz, rgb, max_range=distance + 0.5,
                                                 min_height=MIN_HEIGHT, seed=k)
            T_tc = np.linalg.inv(T_wt) @ T_wc
            obj = pc.transform(T_tc, obj)
            keep = np.linalg.norm(obj[:, :2], axis=1) < TURNTABLE_RADIUS
            obj, col = obj[keep], col[keep]
            keep = pc.cluster(obj, eps=eps, min_points=6) >= 0
            xyz_all.append(obj[keep])
            rgb_all.append(col[keep])
    finally:
        for name in bodies:
            camera.hide(name)
    xyz, rgb = np.vstack(xyz_all), np.vstack(rgb_all)
    if len(xyz) == 0:
        raise ValueError("the scan saw nothing above the turntable")
    # fuse (to a few times `points`, or at FUSE_VOXEL), drop isolated noise above the plane,
    # fuse to `points`
    if points is None:
        xyz, rgb = pc.from_o3d(pc.to_o3d(xyz, rgb).voxel_down_sample(FUSE_VOXEL))
    else:
        xyz, rgb = _fuse(xyz, rgb, 4 * points)
    # DBSCAN; over the 1 mm fused assembly from the grid: the same labels, faster (pad bench
    # registration)
    lab = (pc.cluster_dense if points is None else pc.cluster)(xyz, eps=0.006, min_points=6)
    sizes = np.bincount(lab[lab >= 0]) if (lab >= 0).any() else np.zeros(1, int)
    # the object's pieces (a floating bolt is one) are big; specks of noise are not
    keep = (lab >= 0) & (sizes[np.maximum(lab, 0)] >= max(30, 0.02 * sizes.max()))
    if points is None:
        return xyz[keep], rgb[keep]
    return _fuse(xyz[keep], rgb[keep], points)


def _fuse(xyz: np.ndarray, rgb: np.ndarray, points: int) -> tuple[np.ndarray, np.ndarray]:
    """Voxel filter with the voxel found by bisection so that about ``points`` remain."""
    cloud = pc.to_o3d(xyz, rgb)
    if len(xyz) <= points:
        return pc.from_o3d(cloud)
    lo, hi = 1e-4, 0.02
    best = None
    for _ in range(18):
        mid = np.sqrt(lo * hi)
        n = len(cloud.voxel_down_sample(mid).points)
        best = mid
        if abs(n - points) <= 0.03 * points:
            break
        lo, hi = (mid, hi) if n > points else (lo, mid)
    return pc.from_o3d(cloud.voxel_down_sample(best))


def scan_part(name: str, rng: np.random.Generator, camera: rgbd.RGBDCamera | None = None, *,
              views: int = SCAN_VIEWS, points: int = SCAN_POINTS,
              distance: float = SCAN_DISTANCE) -> Scan:
    """The 3D model of catalog part ``name``: scanned at the turntable centre from ``views``
    known turntable angles and merged, so it is in the part's own frame (``T_frame_reference``
    is the identity)."""
    catalog.get(name)
    own = camera is None
    cam = camera or scanner_camera()
    try:
        xyz, rgb = _capture_merged(cam, {name: np.eye(4)}, views, rng, points, distance)
    finally:
        if own:
            cam.close()
    return Scan(xyz, rgb, np.eye(4))


def scan_assembly(reference: str, parts_in_ref_frame: dict[str, np.ndarray],
                  rng: np.random.Generator, camera: rgbd.RGBDCamera | None = None, *,
                  views: int = SCAN_VIEWS, points: int | None = None,
                  distance: float = SCAN_DISTANCE, offset: float = 0.02) -> Scan:
    """The 3D model CM of an assembled part: the ``reference`` part at a random pose on the
    turntable (a turn in [0, 2π), a shift up to ``offset`` m) and each attached part at its
    pose in the reference's frame (``parts_in_ref_frame``: name → 4×4), scanned and merged in the
    turntable frame. ``T_frame_reference`` is the reference's true pose there. With ``points``
    None the views are fused at :data:`FUSE_VOXEL` (about 15–25 k points for the red board
    assembly; each registration downsamples it to its part's voxel), else to about ``points``."""
    catalog.get(reference)
    for n, T in parts_in_ref_frame.items():
        catalog.get(n)
        if np.asarray(T).shape != (4, 4):
            raise ValueError(f"pose of {n!r} must be 4×4, got {np.asarray(T).shape}")
    if reference in parts_in_ref_frame:
        raise ValueError(f"{reference!r} is the reference; it cannot also be attached to itself")
    r = offset * np.sqrt(rng.uniform())
    a = rng.uniform(0, 2 * np.pi)
    T_tr = pose([r * np.cos(a), r * np.sin(a), 0.0], rng.uniform(0, 2 * np.pi))
    bodies = {reference: T_tr, **{n: T_tr @ np.asarray(T, float)
                                  for n, T in parts_in_ref_frame.items()}}
    own = camera is None
    cam = camera or scanner_camera()
    try:
        xyz, rgb = _capture_merged(cam, bodies, views, rng, points, distance)
    finally:
        if own:
            cam.close()
    return Scan(xyz, rgb, T_tr)


def _T_world(tl: Timeline, name: str, frame: int) -> np.ndarray:
    i = tl.objects.index(name)
    return pose(tl.obj_pos[frame, i], float(tl.obj_yaw[frame, i]))


def step_truths(tl: Timeline, steps: list[Step] | None = None) -> list[StepTruth]:
    """From a rendered timeline (e.g. of :func:`pad.sims.scenario.pad_task`): after each step,
    the pose of the step's part in its reference part's frame (Table 5.4: the bolt inserted in
    the red board's hole, hammered 34 mm down, wrenched 30°, the nut aligned to the other hole, the
    screw inserted through it, screwed), and every part attached so far. Read once the step's effect has been
    applied: at the start of the next step (or the end of the timeline)."""
    segs = tl.segments
    out: list[StepTruth] = []
    attached: list[str] = []
    for i, s in enumerate(segs):
        ref = s.part2
        if ref is None:
            raise ValueError(f"step {i} ({s.action} {s.target}) has no reference part")
        frame = (int(round(segs[i + 1].t0 * tl.rate)) if i + 1 < len(segs) else tl.n - 1)
        frame = min(frame, tl.n - 1)
        if s.target not in attached:
            attached.append(s.target)
        T_wr = _T_world(tl, ref, frame)
        inv = np.linalg.inv(T_wr)
        rel = {n: inv @ _T_world(tl, n, frame) for n in attached}
        out.append(StepTruth(s.step, s.action, s.target, ref, rel[s.target], rel))
    return out


def template_captures(names, rng: np.random.Generator, camera: rgbd.RGBDCamera):
    """The Lazy Susan template views of 4.3.1 for each catalog object in ``names``: 2 views of a
    rotationally symmetric object, 4 of any other (:func:`pad.sims.rgbd.template_views`), seen by
    ``camera`` from 45° above as the RGB-D actor's template mode does. Yields
    (name, xyz camera frame, rgb, T_world_camera, T_world_object) — the input of
    :meth:`pad.core.objects.TemplateLibrary.add_view`. The sensor stands back for an object
    taller than 20 cm (a cereal box), whose top would otherwise leave the view."""
    for name in names:
        _ensure(camera, name)
        n = rgbd.template_views(name)
        height = catalog.get(name).size[2]
        T_wc = rgbd.lazy_susan_camera(0.6 + 2.0 * max(0.0, height - 0.2))
        try:
            for k in range(n):
                T_wo = turntable_pose(2 * np.pi * k / n)
                camera.place(name, T_wo[:3, 3], _quat(T_wo[:3, :3]))
                xyz, rgb = camera.capture(T_wc, rng)
                yield name, xyz, rgb, T_wc, T_wo
        finally:
            camera.hide(name)
