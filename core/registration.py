"""Assembly-state estimation by point-cloud registration (dissertation 5.3.1, Eq. 5.8–5.11).

Two-step registration (5.3.1): FPFH features (Rusu et al. 2009) matched by RANSAC — the scheme
of PCL's Sample Consensus Initial Alignment (SAC-IA) and Open3D's
``registration_ransac_based_on_feature_matching``, here in numpy
(:func:`pad.core.pointcloud.ransac_matching`) because Open3D's multi-threaded RANSAC and ICP can
return a different pose for the same seed — give an initial alignment that does not depend on
where the source starts; point-to-plane ICP (:func:`pad.core.pointcloud.icp`) then refines it. Voxel sizes scale with the part (small parts need a
denser sampling, 5.4.1). :func:`register` also runs ICP alone or RANSAC alone, for the robustness
comparison of Fig. 5.9.

The assembly state S is the pose of the non-reference part in the reference part's frame (5.3.1).
Each part model is registered to the 3D model CM_i of the assembled part after action i: T_ri is
then the pose of the reference model in CM_i and T_pi that of the part model. Eq. 5.11 (a step
whose models differ from the previous step's) is S_i = T_ri⁻¹ · T_pi. Eq. 5.10 (same models as
step i − 1) is S_i = T_ri⁻¹ · S_{i−1} · T_pi with T_ri, T_pi the pose *changes* of each part
since step i − 1, in the part's own frame: T_ri = (P_r^{i−1})⁻¹ · P_r^i where P_r^i is the
reference model's registration into CM_i (likewise T_pi) — with these, Eq. 5.10 equals Eq. 5.11
applied to step i, which :func:`assembly_state` tests rely on. Table 5.4 carries the assembled
model forward: after step 3 the scan of CP3, expressed in the reference part's frame by
:func:`carry_forward`, is the reference model of step 4.

Symmetry. A solid of revolution (nut, screw) has an unobservable rotation about its axis; a plain
box board looks the same turned 180° about its vertical axis. "For some symmetrical parts, the
rotation angle cannot be uniquely determined" (5.4.3): the result says so (``symmetry_ambiguous``
and which of ψ, θ, φ), and picks the branch closest to the previous state (continuity) rather
than the arbitrary one RANSAC found. The square bolt is round at the registration's voxel, but
its head shows its turn in the scan's finer detail (:func:`observe_turn`), so Eq. 5.15's 30°
wrench is estimated, not assumed.

Failures are values, not made-up states: an empty cloud, too few points, or a result whose
overlap (fitness) is below a threshold gives a :class:`RegistrationFailure` / :class:`StateFailure`
with the reason. Bad arguments (wrong shapes, unknown method) raise ValueError.
"""
from __future__ import annotations

import hashlib
import time
from collections import OrderedDict
from dataclasses import dataclass, field, replace

import numpy as np
import open3d as o3d
from scipy.optimize import minimize_scalar
from scipy.spatial import cKDTree

from . import pointcloud as pc
from .parallel import pool_map

__all__ = [
    "MIN_POINTS", "Registration", "RegistrationFailure", "Symmetry", "AssemblyState",
    "StateFailure", "part_voxel", "register", "register_hypotheses", "state_from_transform",
    "transform_from_state",
    "assembly_state", "pose_change", "rotational_symmetry", "observe_turn", "ambiguous_angle",
    "carry_forward",
    "estimate_state", "rotation_error_deg", "axis_error_deg",
]

_REG = o3d.pipelines.registration
METHODS = ("both", "icp", "ransac")
#: a cloud needs this many points (before and after downsampling) to be registered
MIN_POINTS = 30
#: below this fitness (share of source points with a target point within one voxel) the two
#: clouds are taken not to overlap
MIN_FITNESS = 0.3


# --- results ------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Registration:
    """A successful registration: ``T`` (4×4) maps source points onto the target."""

    T: np.ndarray
    fitness: float        # share of source points with a target point within ``voxel``
    rmse: float           # [m] RMS distance of those inlier correspondences
    time_s: float
    method: str
    voxel: float          # [m]
    n_source: int         # points after downsampling
    n_target: int
    ok: bool = field(default=True, init=False)


@dataclass(frozen=True)
class RegistrationFailure:
    """No usable registration, and why."""

    reason: str
    method: str
    time_s: float = 0.0
    fitness: float = 0.0
    ok: bool = field(default=False, init=False)
    T: None = field(default=None, init=False)


def _check_cloud(xyz, role: str, min_points: int = MIN_POINTS) -> np.ndarray:
    xyz = np.asarray(xyz, float)
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise ValueError(f"{role} cloud must have shape (N, 3), got {xyz.shape}")
    if len(xyz) == 0:
        raise _TooFew(f"{role} cloud is empty")
    if not np.isfinite(xyz).all():
        raise ValueError(f"{role} cloud has non-finite coordinates")
    if len(xyz) < min_points:
        raise _TooFew(f"{role} cloud has {len(xyz)} points, fewer than the minimum {min_points}")
    return xyz


def _as_cloud(xyz, role: str) -> np.ndarray:
    xyz = np.asarray(xyz, float)
    if xyz.size == 0:
        return np.zeros((0, 3))
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise ValueError(f"{role} must have shape (N, 3), got {xyz.shape}")
    return xyz


class _TooFew(ValueError):
    """An input that is well-formed but cannot be registered (becomes a failure result)."""


def part_voxel(xyz: np.ndarray, per_object: float = 20.0) -> float:
    """Registration voxel [m] scaled to a part: the diagonal of its extent (1st–99th
    percentile per axis, so a stray speck does not count) / ``per_object``, clamped to 1.5–6 mm
    (about 5–6 mm for a 15 cm part, the setting measured to work; 2 mm for the bolt)."""
    xyz = np.asarray(xyz, float)
    ext = np.percentile(xyz, 99, axis=0) - np.percentile(xyz, 1, axis=0)
    return pc.voxel_for(ext, per_object=per_object, lo=0.0015, hi=0.006)


class _Memo:
    """The last few downsampled clouds (with normals where asked) and FPFH features, keyed by
    the cloud's bytes and the voxel (one registration thread uses it): a part model is scanned
    once before the task (5.3.1) and registered at every step, and one step downsamples its
    assembled model at the same voxel for several stages; this does that work once. Callers must not modify what it returns."""

    def __init__(self, size: int = 24):
        self.size, self.items = size, OrderedDict()

    def get(self, key, make):
        if key in self.items:
            self.items.move_to_end(key)
            return self.items[key]
        value = self.items[key] = make()
        if len(self.items) > self.size:
            self.items.popitem(last=False)
        return value


_MEMO = _Memo()


def _key(xyz: np.ndarray) -> tuple:
    a = np.ascontiguousarray(xyz)
    return hashlib.blake2b(a.view(np.uint8), digest_size=16).digest(), a.shape, a.dtype.str


def _prepare(xyz: np.ndarray, voxel: float, role: str, check: bool = True,
             key: tuple | None = None, normals: bool = True):
    """``xyz`` downsampled to ``voxel``, with ``normals`` (2.5 voxels, 30 neighbours, facing
    up) if asked; ``key``: ``_key(xyz)``, when the caller has it."""
    key = key or _key(xyz)
    down = _MEMO.get(key + ("cloud", float(voxel)), lambda: pc.downsample(pc.to_o3d(xyz), voxel))
    if check and len(down.points) < MIN_POINTS:
        raise _TooFew(f"{role} cloud has {len(down.points)} points after {voxel * 1e3:.1f} mm "
                      f"downsampling, fewer than the minimum {MIN_POINTS}")
    if not normals:
        return down

    def with_normals():
        out = o3d.geometry.PointCloud(down)
        out.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2.5 * voxel, max_nn=30))
        out.orient_normals_towards_camera_location(
            np.asarray(out.get_center()) + np.array([0.0, 0.0, 10.0]))
        return out
    return _MEMO.get(key + ("normals", float(voxel)), with_normals)


def _features(xyz: np.ndarray, voxel: float, role: str, key: tuple | None = None):
    """(downsampled cloud, its FPFH features of radius 5 voxels)."""
    key = key or _key(xyz)
    down = _prepare(xyz, voxel, role, key=key)
    return down, _MEMO.get(key + ("fpfh", float(voxel)), lambda: pc.fpfh(down, 5.0 * voxel))


def register(source: np.ndarray, target: np.ndarray, voxel: float | None = None, *,
             method: str = "both", seed: int = 0, init: np.ndarray | None = None,
             min_fitness: float = MIN_FITNESS, ransac_iterations: int = 50_000,
             icp_iterations: int = 25, hypotheses: int = 1) -> Registration | RegistrationFailure:
    """Register ``source`` (N, 3) onto ``target`` (M, 3) [m] (5.3.1).

    ``method``: ``"both"`` — FPFH + RANSAC initial alignment (SAC-IA) then point-to-plane ICP
    (the dissertation's approach); ``"ransac"`` — the initial alignment alone; ``"icp"`` — ICP
    alone from ``init`` (identity by default: "without initial alignment", Fig. 5.9 (c)).
    ``voxel`` defaults to :func:`part_voxel` of the source: features and RANSAC run on clouds
    downsampled to ``voxel`` (FPFH radius 5 voxels, inlier distance 1.5 voxels), ICP on clouds
    downsampled to half of it. ``fitness`` and ``rmse`` are measured on the half-voxel clouds
    with correspondences within one voxel. With ``hypotheses`` > 1, RANSAC runs from that many
    seeds and the best-fitting refined result is returned. Deterministic for a ``seed``.
    """
    out = register_hypotheses(source, target, voxel, method=method, seed=seed, init=init,
                              min_fitness=min_fitness, ransac_iterations=ransac_iterations,
                              icp_iterations=icp_iterations, hypotheses=hypotheses)
    return out if isinstance(out, RegistrationFailure) else out[0]


def register_hypotheses(source: np.ndarray, target: np.ndarray, voxel: float | None = None, *,
                        method: str = "both", seed: int = 0, init: np.ndarray | None = None,
                        min_fitness: float = MIN_FITNESS, ransac_iterations: int = 50_000,
                        icp_iterations: int = 25, hypotheses: int = 1,
                        alternatives: tuple[np.ndarray, ...] = ()
                        ) -> list[Registration] | RegistrationFailure:
    """:func:`register` from ``hypotheses`` RANSAC seeds (features computed once): every
    distinct refined result above ``min_fitness``, best fitness first (each ``time_s`` is the
    total). For ``"icp"`` there is one hypothesis (``init``). Each start T is also tried as
    T · A for every 4×4 A in ``alternatives`` (in the source's frame: e.g. a symmetric part
    turned upside down, which a hidden face leaves nearly as good)."""
    if method not in METHODS:
        raise ValueError(f"method {method!r} is not one of {', '.join(METHODS)}")
    if hypotheses < 1:
        raise ValueError(f"hypotheses must be ≥ 1, got {hypotheses}")
    t0 = time.perf_counter()
    try:
        src = _check_cloud(source, "source")
        tgt = _check_cloud(target, "target")
        if voxel is None:
            voxel = part_voxel(src)
        if not voxel > 0:
            raise ValueError(f"voxel must be > 0, got {voxel}")
        ks, kt = _key(src), _key(tgt)
        s_down, t_down = (_prepare(src, voxel, "source", key=ks),
                          _prepare(tgt, voxel, "target", key=kt))
    except _TooFew as e:
        return RegistrationFailure(str(e), method, time.perf_counter() - t0)
    T0 = np.eye(4) if init is None else np.asarray(init, float)
    if T0.shape != (4, 4):
        raise ValueError(f"init must be 4×4, got {T0.shape}")
    starts = [T0]
    if method in ("both", "ransac"):
        (_, f_s), (_, f_t) = (_features(src, voxel, "source", ks),
                              _features(tgt, voxel, "target", kt))
        # the seeds on two threads (numpy's work is outside the GIL: `pad bench registration`)
        starts = [T for T, _ in pool_map(
            lambda h: pc.ransac_matching(np.asarray(s_down.points), np.asarray(t_down.points),
                                         f_s, f_t, 1.5 * voxel, seed=int(seed) + 7919 * h,
                                         iterations=ransac_iterations), range(hypotheses))]
    starts = starts + [T @ np.asarray(A, float) for T in starts for A in alternatives]
    s_fine = _prepare(src, voxel / 2, "source", check=False, key=ks, normals=False)
    t_fine = _prepare(tgt, voxel / 2, "target", check=False, key=kt)
    if method in ("both", "icp"):
        trees = _Trees(t_down, t_fine)
        # the coarse stage for every start; only distinct, promising ones go on to the fine one
        coarse = _icp_coarse(s_down, trees, starts, voxel, icp_iterations if len(starts) == 1
                             else min(icp_iterations, 15), generous=(method == "icp"))
        coarse.sort(key=lambda r: -r[1])
        kept: list[np.ndarray] = []
        for T, f in coarse:
            if len(kept) < MAX_REFINED and f >= REFINE_SHARE * coarse[0][1] and not any(
                    np.linalg.norm(T[:3, 3] - K[:3, 3]) < 0.5 * voxel
                    and rotation_error_deg(T, K) < 2.0 for K in kept):
                kept.append(T)
        # successive halving: every kept start a few fine iterations, then only those fitting
        # within the near-tie share of the best go on (an upside-down start of a small part
        # drifts the whole budget at ~0.7 of the best fit)
        left = icp_iterations
        if len(kept) > 1 and icp_iterations > PRUNE_AFTER:
            first = _icp_fine(s_fine, trees, kept, voxel, PRUNE_AFTER)
            top = max(f for _, f in first)
            kept = [T for T, f in first if f >= REFINE_SHARE * top]
            left -= PRUNE_AFTER
        starts = [T for T, _ in _icp_fine(s_fine, trees, kept, voxel, left)]
    results, best_fit = [], 0.0
    for T in starts:
        ev = _REG.evaluate_registration(s_fine, t_fine, voxel, T)
        best_fit = max(best_fit, ev.fitness)
        if ev.fitness < min_fitness:
            continue
        if any(np.abs(r[0] - T).max() < 1e-6 for r in results):
            continue
        results.append((T, float(ev.fitness), float(ev.inlier_rmse)))
    dt = time.perf_counter() - t0
    if not results:
        return RegistrationFailure(
            f"fitness {best_fit:.2f} is below {min_fitness:.2f}: the clouds do not overlap "
            f"after registration", method, dt, float(best_fit))
    results.sort(key=lambda r: -r[1])
    return [Registration(pc.settle(T), round(f, 9), round(e, 12), dt, method, float(voxel),
                         len(s_down.points), len(t_down.points)) for T, f, e in results]


FINE_POINTS = 800   # source points in the fine ICP stage
COARSE_POINTS = 500 # … and in the coarse one (the keypoints evenly thinned: a nut has 840)
MAX_REFINED = 8     # coarse results refined further (two starts and their flipped variants)
REFINE_SHARE = 0.85 # … those fitting at least this share of the best coarse fit (the near-tie
                    # share estimate_state keeps; 0.7 refined more for the same result over
                    # `pad eval registration`, 0.95 lost the screw's flipped start)


PRUNE_AFTER = 5     # fine iterations every kept start gets before the near-tie share prunes


class _Trees:
    """KD-trees of the target clouds, built once per registration."""

    def __init__(self, t_down, t_fine):
        self.down = (np.asarray(t_down.points), np.asarray(t_down.normals))
        self.fine = (np.asarray(t_fine.points), np.asarray(t_fine.normals))
        self.down_tree, self.fine_tree = cKDTree(self.down[0]), cKDTree(self.fine[0])


def _icp_coarse(s_down, trees: _Trees, starts: list[np.ndarray], voxel: float,
                iterations: int, generous: bool) -> list[tuple[np.ndarray, float]]:
    """The coarse stage of point-to-plane ICP from every start at once: correspondences within
    2 voxels on the voxel clouds (``generous``: first within 4 voxels, as a plain ICP with a
    generous radius would) → [(T, fitness)]."""
    src = np.asarray(s_down.points)
    if len(src) > COARSE_POINTS:
        src = src[np.linspace(0, len(src) - 1, COARSE_POINTS).astype(int)]
    out = [(T, 0.0) for T in starts]
    for r in ((4.0, 2.0) if generous else (2.0,)):
        out = [(T, fit) for T, fit, _ in _icp_starts(
            src, trees.down[0], [T for T, _ in out], r * voxel, tree=trees.down_tree,
            target_normals=trees.down[1], iterations=iterations)]
    return out


def _icp_fine(s_fine, trees: _Trees, starts: list[np.ndarray], voxel: float, iterations: int
              ) -> list[tuple[np.ndarray, float]]:
    """The fine stage: the half-voxel source (evenly thinned to FINE_POINTS: voxel centroids
    bias edges, so not the keypoints) against the dense target, within 0.8 voxel → [(T,
    fitness)]. Numpy (:func:`pad.core.pointcloud.icp`), so a seed gives the same path every
    time."""
    src = np.asarray(s_fine.points)
    if len(src) > FINE_POINTS:
        src = src[np.linspace(0, len(src) - 1, FINE_POINTS).astype(int)]
    return [(T, f) for T, f, _ in _icp_starts(src, trees.fine[0], starts, 0.8 * voxel,
                                              tree=trees.fine_tree,
                                              target_normals=trees.fine[1],
                                              iterations=iterations)]


def _icp_starts(src, tgt, starts: list[np.ndarray], max_distance: float, **kw) -> list:
    """:func:`pc.icp` from each of ``starts``, on two threads (the KD-tree queries run outside
    the GIL); each result is the one-thread one, in order."""
    return pool_map(lambda T: pc.icp(src, tgt, T, max_distance, **kw), starts)


# --- Eq. 5.8 / 5.9: transform ↔ state -----------------------------------------------------------

STATE_KEYS = ("D_x", "D_y", "D_z", "psi", "theta", "phi")


def state_from_transform(T: np.ndarray) -> dict[str, float]:
    """{D_x, D_y, D_z [m], ψ, θ, φ [rad]} of a 4×4 transform (Eq. 5.8, 5.9):
    ψ = atan2(R32, R33), θ = −asin(R31), φ = atan2(R21, R11) — the angles about X, Y, Z of
    R = Rz(φ)·Ry(θ)·Rx(ψ) (scipy ``Rotation.from_euler('xyz', [ψ, θ, φ])``, extrinsic x-y-z)."""
    T = np.asarray(T, float)
    if T.shape != (4, 4):
        raise ValueError(f"a transform is 4×4, got {T.shape}")
    R = T[:3, :3]
    return {"D_x": float(T[0, 3]), "D_y": float(T[1, 3]), "D_z": float(T[2, 3]),
            "psi": float(np.arctan2(R[2, 1], R[2, 2])),
            "theta": float(-np.arcsin(np.clip(R[2, 0], -1.0, 1.0))),
            "phi": float(np.arctan2(R[1, 0], R[0, 0]))}


def transform_from_state(state: dict[str, float]) -> np.ndarray:
    """The 4×4 transform of a state (inverse of :func:`state_from_transform`)."""
    missing = [k for k in STATE_KEYS if k not in state]
    if missing:
        raise ValueError(f"state is missing {', '.join(missing)}")
    ps, th, ph = state["psi"], state["theta"], state["phi"]
    cx, sx, cy, sy, cz, sz = np.cos(ps), np.sin(ps), np.cos(th), np.sin(th), np.cos(ph), np.sin(ph)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    T = np.eye(4)
    T[:3, :3] = Rz @ Ry @ Rx
    T[:3, 3] = [state["D_x"], state["D_y"], state["D_z"]]
    return T


# --- Eq. 5.10 / 5.11 ----------------------------------------------------------------------------

def _check44(T, name):
    T = np.asarray(T, float)
    if T.shape != (4, 4):
        raise ValueError(f"{name} must be 4×4, got {T.shape}")
    return T


def _shift(d: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = d
    return T


def _inv(T: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def assembly_state(T_ref: np.ndarray, T_part: np.ndarray,
                   S_prev: np.ndarray | None = None) -> np.ndarray:
    """The assembly state S_i (4×4) after action i (5.3.1).

    Without ``S_prev`` — Eq. 5.11, models different from step i − 1's: ``T_ref``, ``T_part`` are
    the registrations of the reference and part models into the assembled model CM_i, and
    S_i = T_ri⁻¹ · T_pi. With ``S_prev`` — Eq. 5.10, the same models: ``T_ref``, ``T_part`` are
    each part's pose change since step i − 1 in its own frame (:func:`pose_change`), and
    S_i = T_ri⁻¹ · S_{i−1} · T_pi.
    """
    T_ref, T_part = _check44(T_ref, "T_ref"), _check44(T_part, "T_part")
    if S_prev is None:
        return _inv(T_ref) @ T_part
    return _inv(T_ref) @ _check44(S_prev, "S_prev") @ T_part


def pose_change(P_prev: np.ndarray, P_now: np.ndarray) -> np.ndarray:
    """A part's pose change between two registrations of the same model, in the part's own frame:
    (P_{i−1})⁻¹ · P_i (so P_i = P_{i−1} · change) — the T_ri / T_pi of Eq. 5.10."""
    return _inv(_check44(P_prev, "P_prev")) @ _check44(P_now, "P_now")


def carry_forward(assembled: np.ndarray, T_ref: np.ndarray,
                  voxel: float | None = 0.0015) -> np.ndarray:
    """The assembled model CM_i expressed in the reference part's frame (inverse of the
    reference's registration ``T_ref`` into CM_i), voxel-filtered to ``voxel`` (None: kept
    whole): the reference model of the next step when Table 5.4 moves on to the assembled part
    (CP3 → step 4)."""
    xyz = pc.transform(_inv(_check44(T_ref, "T_ref")), np.asarray(assembled, float))
    if voxel is None or len(xyz) == 0:
        return xyz
    return np.asarray(pc.downsample(pc.to_o3d(xyz), voxel).points)


# --- symmetry -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Symmetry:
    """A model's rotational symmetry: ``order`` 0 = none, −1 = continuous (a solid of
    revolution), n ≥ 2 = turning by 360°/n about ``axis`` (unit, model frame) through ``center``
    leaves it unchanged."""

    order: int
    axis: np.ndarray
    center: np.ndarray

    @property
    def continuous(self) -> bool:
        return self.order == -1

    @property
    def any(self) -> bool:
        return self.order != 0

    def rotation(self, angle: float) -> np.ndarray:
        """4×4 rotation by ``angle`` about the symmetry axis (through ``center``)."""
        R = _axis_angle(self.axis, angle)
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = self.center - R @ self.center
        return T


    def flip(self) -> np.ndarray:
        """4×4 half turn about an axis perpendicular to the symmetry axis, through ``center``:
        the part upside down."""
        a = self.axis / np.linalg.norm(self.axis)
        p = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        return Symmetry(self.order, p, self.center).rotation(np.pi)


NO_SYMMETRY = Symmetry(0, np.array([0.0, 0.0, 1.0]), np.zeros(3))


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def rotational_symmetry(xyz: np.ndarray, voxel: float | None = None,
                        tolerance: float = 0.6) -> Symmetry:
    """Detect a model's rotational symmetry about one of its principal axes: the model turned
    about the axis through its centroid must land on itself (median nearest-neighbour distance
    within ``tolerance`` voxels and 90 % within 2 voxels) for 30°, 60°, 90°, 135° (continuous:
    a solid of revolution) or for 360°/n only (n = 4, 3, 2). A discrete symmetry's axis and centre
    are then refined by ICP of the turned model onto itself."""
    xyz = _check_cloud(xyz, "model")
    voxel = part_voxel(xyz) if voxel is None else voxel
    down = np.asarray(pc.downsample(pc.to_o3d(xyz), voxel).points)
    if len(down) < MIN_POINTS:
        return NO_SYMMETRY
    c = xyz.mean(0)            # the full cloud's centroid: voxel averaging biases the grid's
    _, vecs = np.linalg.eigh(np.cov((down - c).T))
    tree = cKDTree(down)

    def lands(axis, angle):
        p = (down - c) @ _axis_angle(axis, angle).T + c
        d, _ = tree.query(p)
        return np.median(d) < tolerance * voxel and np.quantile(d, 0.9) < 2.0 * voxel

    best = NO_SYMMETRY
    for k in range(3):
        axis = vecs[:, k] * (1 if vecs[2, k] >= 0 else -1)
        if all(lands(axis, np.deg2rad(a)) for a in (30, 60, 90, 135)):
            return Symmetry(-1, axis, c)
        for n in (4, 3, 2):
            if lands(axis, 2 * np.pi / n) and n > best.order:
                best = Symmetry(n, axis, c)
                break
    if best.order >= 2:
        best = _refine_symmetry(xyz, best, voxel)
    return best


def _refine_symmetry(xyz: np.ndarray, sym: Symmetry, voxel: float) -> Symmetry:
    """ICP of the model turned by 360°/n onto itself; the axis and a centre on it from the
    refined transform g: R_g's rotation axis, and (I − R_g)·c = t_g solved nearest the centroid."""
    g0 = sym.rotation(2 * np.pi / sym.order)
    fine = _prepare(xyz, voxel / 2, "model", check=False)
    pts = np.asarray(fine.points)
    g, _, _ = pc.icp(pts, pts, g0, voxel, target_normals=np.asarray(fine.normals), iterations=50)
    R, t = g[:3, :3], g[:3, 3]
    w, V = np.linalg.eig(R)
    axis = np.real(V[:, np.argmin(np.abs(w - 1.0))])
    axis = axis / np.linalg.norm(axis) * (1 if axis @ sym.axis >= 0 else -1)
    A = np.eye(3) - R
    c = sym.center + np.linalg.lstsq(A, t - A @ sym.center, rcond=None)[0]
    c = c - axis * ((c - sym.center) @ axis)       # keep the centre level with the centroid
    if np.degrees(np.arccos(np.clip(axis @ sym.axis, -1, 1))) > 10:
        return sym                                 # ICP wandered off: keep the PCA estimate
    return Symmetry(sym.order, axis, c)


def ambiguous_angle(S: np.ndarray, axis: np.ndarray) -> str:
    """Which of ψ, θ, φ (about the reference frame's X, Y, Z) the rotation about the part's
    symmetry ``axis`` (part frame) mostly shows up in, for the state ``S``."""
    v = np.abs(np.asarray(S, float)[:3, :3] @ np.asarray(axis, float))
    return ("psi", "theta", "phi")[int(np.argmax(v))]


def _closest_about_axis(S: np.ndarray, S_prev: np.ndarray, sym: Symmetry) -> np.ndarray:
    """The turn g about the part's continuous symmetry axis making S · g closest in rotation to
    S_prev: maximise trace(M · R(a, α)), M = R_prevᵀ R (closed form)."""
    a = sym.axis / np.linalg.norm(sym.axis)
    M = S_prev[:3, :3].T @ S[:3, :3]
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    A = np.trace(M) - a @ M @ a
    B = np.trace(M @ K)
    return sym.rotation(float(np.arctan2(B, A)))


TURN_STEP_DEG = 4.0     # the turn profile's coarse sampling
#: the turn profile's worst RMS over its best at least this → the turn is observed
TURN_CONTRAST = 1.45
#: only scene points at least this share of the part's radius from its axis: a turn α moves a
#: point r·α, so the shaft and the middle of the head add noise, not signal. The bolt's worst
#: rotation error over 10 six-step runs: all points 3.45°, beyond 0.5 3.08°, beyond 0.7 2.75°
#: (a probe outside the repo; the first and the last also by `pad eval registration`)
TURN_BAND = 0.7


def observe_turn(part: np.ndarray, scene: np.ndarray, T_part: np.ndarray, sym: Symmetry,
                 voxel: float) -> tuple[np.ndarray, float | None]:
    """The turn about a part's symmetry axis, where the scene shows it although the model is a
    solid of revolution at the registration's voxel: the dissertation's square bolt (5.4.3) has
    a square head on a round shaft, so its turn — Eq. 5.15's 30° wrench — is in the scan's
    finer detail. The ``scene`` points around the registered part (``T_part``), in its frame
    and beyond :data:`TURN_BAND` of its radius, are compared with the model turned about
    ``sym``'s axis: the RMS of each scene point's distance to the nearest model point (scene →
    model, so the faces the assembly hides do not count), every :data:`TURN_STEP_DEG` on the
    scene thinned to the voxel. When that profile's worst is at least :data:`TURN_CONTRAST`
    times its best (measured by a probe outside the repo on five runs of
    :func:`pad.evals.registration.six_step`: the nut, the screw and a round-headed bolt
    1.06–1.18, the square bolt 1.85–2.10), the turn is observed: of the minima within a quarter
    of the profile's depth of the deepest (a square's four), the nearest to the pose as given
    (the continuity prior's branch) is taken, then refined on the scene thinned to a third of
    the voxel within two steps of it (scipy's bounded Brent search; near its minimum the
    profile is smooth only at that finer resolution). Returns ``(T_part · turn, turn [deg])``,
    or ``(T_part, None)`` when the profile is flat (a solid of revolution) or the scene holds
    too few points of the part. A square's turn is known modulo 90°: a step that turns it more
    than 45° is read as the turn the other way."""
    a = sym.axis / np.linalg.norm(sym.axis)
    loc = pc.transform(_inv(T_part), np.asarray(scene, float)) - sym.center
    rel = np.asarray(part, float) - sym.center
    h_m = rel @ a
    r_max = float(np.max(np.linalg.norm(rel - np.outer(h_m, a), axis=1)))
    h = loc @ a
    r = np.linalg.norm(loc - np.outer(h, a), axis=1)
    near = loc[(h >= h_m.min() - voxel) & (h <= h_m.max() + voxel) & (r <= r_max + voxel)
               & (r >= TURN_BAND * r_max)]
    if len(near) < MIN_POINTS:
        return T_part, None
    tree = cKDTree(rel)

    def profile(pts: np.ndarray, angles) -> np.ndarray:   # the model turned by +α is the scene
        R = np.stack([_axis_angle(a, -np.deg2rad(x)) for x in angles])          # turned by −α
        d = tree.query((pts @ R.transpose(0, 2, 1)).reshape(-1, 3), workers=-1)[0]
        return np.sqrt(np.mean(d.reshape(len(R), -1) ** 2, axis=1))

    coarse = np.asarray(pc.downsample(pc.to_o3d(near), voxel).points)
    if len(coarse) < 2 * MIN_POINTS:   # a few dozen points can fake a profile (the six-step
        return T_part, None            # task's scans give 107–453 here)
    angles = np.arange(-180.0, 180.0, TURN_STEP_DEG)
    rms = profile(coarse, angles)
    lo, hi = float(rms.min()), float(rms.max())
    if hi <= 0.0 or hi < TURN_CONTRAST * lo:     # flat (or the scene is the model itself)
        return T_part, None
    prev, nxt = np.roll(rms, 1), np.roll(rms, -1)
    minima = np.flatnonzero((rms <= prev) & (rms <= nxt) & (rms <= lo + 0.25 * (hi - lo)))
    c = float(angles[minima[np.argmin(np.abs(angles[minima]))]])
    fine = np.asarray(pc.downsample(pc.to_o3d(near), voxel / 3).points)
    turn = float(minimize_scalar(lambda x: profile(fine, [x])[0], method="bounded",
                                 bounds=(c - 2 * TURN_STEP_DEG, c + 2 * TURN_STEP_DEG),
                                 options={"xatol": 0.1}).x)
    return T_part @ sym.rotation(np.deg2rad(turn)), turn


def _trimmed_icp(source: np.ndarray, target: np.ndarray, T: np.ndarray, voxel: float,
                 keep_within: float = 1.5) -> np.ndarray:
    """Point-to-point ICP (within 0.8 voxel, on half-voxel clouds) of only those source points
    that have a target point within ``keep_within`` voxels at ``T``: a trimmed ICP, which lets
    the visible ends of a part pin it rather than its hidden faces."""
    tgt = _prepare(target, voxel / 2, "target", check=False, normals=False)
    placed = pc.transform(T, source)
    d, _ = cKDTree(np.asarray(tgt.points)).query(placed, distance_upper_bound=keep_within * voxel)
    kept = source[np.isfinite(d)]
    if len(kept) < MIN_POINTS:
        return T
    src = np.asarray(pc.downsample(pc.to_o3d(kept), voxel / 2).points)
    return pc.icp(src, np.asarray(tgt.points), T, 0.8 * voxel, iterations=60)[0]


BRANCH_MARGIN = 0.005   # share of the model's points: one branch fits this much better → it decides


def decide_reference_branch(ref: np.ndarray, assembled: np.ndarray, T: np.ndarray,
                            sym: Symmetry, voxel: float) -> tuple[np.ndarray, Symmetry]:
    """A reference found symmetric at the registration's resolution may be only nearly so: the
    red board is a box whose two holes are not centred (43 mm and −30 mm), so its 180° twin
    differs in two hole-sized patches. Each branch T·g^k (g the turn by 360°/n), refined by ICP,
    is scored by the share of the model's points within half a voxel of the assembled model; when
    the best beats every other by :data:`BRANCH_MARGIN`, the geometry decides and the reference is
    treated as asymmetric (``NO_SYMMETRY``); otherwise the branches stay for the continuity
    prior of :func:`_resolve_branches` (measured on the red board with a bolt: 0.983 vs 0.967)."""
    if sym.order < 2:
        return T, sym
    src = np.asarray(_prepare(ref, voxel / 2, "reference model", check=False,
                              normals=False).points)
    tgt = np.asarray(_prepare(assembled, voxel / 2, "assembled model", check=False,
                              normals=False).points)
    tree = cKDTree(tgt)
    scored = []
    for k in range(sym.order):
        Tk = pc.icp(src, tgt, T @ sym.rotation(2 * np.pi * k / sym.order), 0.8 * voxel,
                    tree=tree)[0]
        d, _ = tree.query(pc.transform(Tk, src))
        scored.append((float(np.mean(d < voxel / 2)), k, Tk))
    scored.sort(key=lambda x: (-x[0], x[1]))
    if scored[0][0] - scored[1][0] >= BRANCH_MARGIN:
        return scored[0][2], NO_SYMMETRY
    return T, sym


def _resolve_branches(P_r, P_p, sym_r: Symmetry, sym_p: Symmetry, S_prior: np.ndarray):
    """Among the poses equivalent under the models' symmetries — the reference turned by
    360°·k/n, the part turned about its axis — the pair whose state is nearest ``S_prior``
    (continuity: an action changes the state less than a symmetric flip does). Ties keep the
    registration's own branch."""
    refs = ([P_r @ sym_r.rotation(2 * np.pi * k / sym_r.order) for k in range(sym_r.order)]
            if sym_r.order >= 2 else [P_r])
    best, best_d = (P_r, P_p), np.inf
    for Pr in refs:
        if sym_p.continuous:
            parts = [P_p @ _closest_about_axis(_inv(Pr) @ P_p, S_prior, sym_p)]
        elif sym_p.order >= 2:
            parts = [P_p @ sym_p.rotation(2 * np.pi * k / sym_p.order)
                     for k in range(sym_p.order)]
        else:
            parts = [P_p]
        for Pp in parts:
            d = _state_distance(_inv(Pr) @ Pp, S_prior)
            if d < best_d - 1e-6:
                best, best_d = (Pr, Pp), d
    return best


def _state_distance(S1: np.ndarray, S2: np.ndarray, scale: float = 0.05) -> float:
    """Translation [m] plus rotation [rad] × ``scale`` m/rad between two states."""
    return float(np.linalg.norm(S1[:3, 3] - S2[:3, 3])
                 + scale * np.deg2rad(rotation_error_deg(S1[:3, :3], S2[:3, :3])))


def rotation_error_deg(R1: np.ndarray, R2: np.ndarray) -> float:
    """Angle [deg] of R1ᵀ R2."""
    R = np.asarray(R1)[:3, :3].T @ np.asarray(R2)[:3, :3]
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0))))


def axis_error_deg(R1: np.ndarray, R2: np.ndarray, axis: np.ndarray) -> float:
    """Angle [deg] between the images of a part's symmetry ``axis`` under R1 and R2 — the
    observable part of the rotation error of a part symmetric about that axis."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    u, v = np.asarray(R1)[:3, :3] @ a, np.asarray(R2)[:3, :3] @ a
    return float(np.degrees(np.arccos(np.clip(u @ v, -1.0, 1.0))))


# --- the pipeline of 5.3.1 ----------------------------------------------------------------------

@dataclass(frozen=True)
class AssemblyState:
    """The estimated state S (pose of the part in the reference part's frame) after one step."""

    S: np.ndarray                 # 4×4
    state: dict                   # Eq. 5.9 {D_x, D_y, D_z [m], psi, theta, phi [rad]}
    T_ref: np.ndarray             # reference model → assembled model (P_r^i)
    T_part: np.ndarray            # part model → assembled model (P_p^i)
    reference: Registration
    part: Registration
    case: int                     # 1: Eq. 5.10 (same models as before), 2: Eq. 5.11
    symmetry_ambiguous: bool      # the part's rotation about its axis is unobservable
    ambiguous_angle: str | None   # "psi" | "theta" | "phi"
    reference_symmetry: int       # order of the reference's symmetry (0 none, -1 continuous)
    time_s: float
    ok: bool = field(default=True, init=False)


@dataclass(frozen=True)
class StateFailure:
    """No state could be estimated for this step, and why."""

    reason: str
    stage: str                    # "reference" | "part"
    time_s: float = 0.0
    ok: bool = field(default=False, init=False)


def estimate_state(reference_model: np.ndarray, part_model: np.ndarray, assembled: np.ndarray, *,
                   previous: AssemblyState | None = None, seed: int = 0,
                   voxel_reference: float | None = None, voxel_part: float | None = None,
                   residual: float | None = None, min_fitness: float = MIN_FITNESS,
                   reference_sym: Symmetry | None = None, part_sym: Symmetry | None = None,
                   part_hypotheses: int = 2, near_tie: float = 0.85,
                   ) -> AssemblyState | StateFailure:
    """Estimate the state after one step (5.3.1) from the part models and the assembled model.

    1. Register the reference model into the assembled model CM_i (FPFH + RANSAC + ICP) → P_r.
    2. Cut the points of CM_i the registered reference explains (within ``residual``, 1.5 part
       voxels by default); register the part model into the rest → P_p, then refine it by a
       trimmed ICP on the model points the assembly shows. (The dissertation registers both
       models to the whole CM_i; cutting the reference first keeps a small part from sliding
       onto the large one.)
    3. If ``previous`` is given (same models as step i − 1: Eq. 5.10) the pose changes
       T_ri = pose_change(previous.T_ref, P_r), T_pi likewise give S_i = T_ri⁻¹ · S_{i−1} · T_pi;
       otherwise (Eq. 5.11) S_i = P_r⁻¹ · P_p.

    A reference only nearly symmetric has its branch decided by the data
    (:func:`decide_reference_branch`). Symmetric branches — the turn of a symmetric reference by
    360°/n, the turn of a symmetric part about its axis — are resolved toward ``previous.S`` (or the identity S_0 of 5.3.1: both
    models made in one frame) and reported. The part is registered from ``part_hypotheses``
    RANSAC seeds; results fitting nearly as well as the best (fitness ≥ ``near_tie`` × best: a
    small nut upside down, whose faces the assembly hides) are near-ties, resolved the same way.
    """
    t0 = time.perf_counter()
    ref, part, cm = (_as_cloud(x, role) for x, role in ((reference_model, "reference model"),
                                                         (part_model, "part model"),
                                                         (assembled, "assembled model")))
    v_ref = voxel_reference or (part_voxel(ref) if len(ref) else 0.005)
    r_ref = register(ref, cm, v_ref, seed=seed, min_fitness=min_fitness)
    if not r_ref.ok:
        return StateFailure(f"reference: {r_ref.reason}", "reference", time.perf_counter() - t0)
    sym_r = reference_sym if reference_sym is not None else rotational_symmetry(ref, v_ref)
    T_ref, sym_r = decide_reference_branch(ref, cm, r_ref.T, sym_r, v_ref)
    r_ref = replace(r_ref, T=T_ref)
    v_part = voxel_part or (part_voxel(part) if len(part) else 0.002)
    cut = residual if residual is not None else max(1.5 * v_part, 0.003)
    placed = np.asarray(pc.downsample(pc.to_o3d(pc.transform(r_ref.T, ref)), cut / 3).points)
    # one query of the whole assembled model: threads halve it (the ICP's small ones they slow)
    d, _ = cKDTree(placed).query(cm, distance_upper_bound=cut + 1e-9, workers=-1)
    rest = cm[d > cut]
    sym_p = (part_sym if part_sym is not None else
             rotational_symmetry(part, v_part) if len(part) >= MIN_POINTS else NO_SYMMETRY)
    alternatives: tuple = ()
    if sym_p.continuous:     # upside down, shifted along the axis (the pivot is unknown)
        h = np.ptp(part @ sym_p.axis)
        alternatives = tuple(sym_p.flip() @ _shift(sym_p.axis * f * h) for f in (-0.5, 0.0, 0.5))
    parts = register_hypotheses(part, rest, v_part, seed=seed + 1, min_fitness=min_fitness,
                                hypotheses=part_hypotheses, alternatives=alternatives)
    if isinstance(parts, RegistrationFailure):
        return StateFailure(f"part: {parts.reason} ({len(rest)} assembled points left after "
                            f"cutting the reference)", "part", time.perf_counter() - t0)
    S_prior = np.eye(4) if previous is None else previous.S
    best = None
    for r_part in parts:
        if r_part.fitness < near_tie * parts[0].fitness:
            continue
        P_r, P_p = _resolve_branches(r_ref.T, r_part.T, sym_r, sym_p, S_prior)
        d = _state_distance(_inv(P_r) @ P_p, S_prior)
        if best is None or d < best[0] - 1e-6:
            best = (d, P_r, P_p, r_part)
    _, P_r, P_p, r_part = best
    # the part's faces the assembly hides (a nut's top under the bolt head) pull ICP along a
    # featureless side; refine once more with only the model points the assembly shows
    t1 = time.perf_counter()
    T_trim = _trimmed_icp(part, rest, r_part.T, v_part)
    P_r, P_p = _resolve_branches(r_ref.T, T_trim, sym_r, sym_p, S_prior)
    turn = None
    if sym_p.continuous:     # round at the voxel; its turn may still show (a square head)
        P_p, turn = observe_turn(part, rest, P_p, sym_p, v_part)
    r_part = replace(r_part, time_s=r_part.time_s + time.perf_counter() - t1)
    if previous is not None:
        S = assembly_state(pose_change(previous.T_ref, P_r), pose_change(previous.T_part, P_p),
                           previous.S)
        case = 1
    else:
        S = assembly_state(P_r, P_p)
        case = 2
    amb = sym_p.any and turn is None
    return AssemblyState(S, state_from_transform(S), P_r, P_p, replace(r_ref, T=P_r),
                         replace(r_part, T=P_p), case, amb,
                         ambiguous_angle(S, sym_p.axis) if amb else None, sym_r.order,
                         time.perf_counter() - t0)
