"""3D object recognition from a coloured point cloud (dissertation 3.3.1, 4.3.1, 5.4.1), and its
calibration into the P(O_i | ψ_o) the Bayesian action models use (Eq. 3.4, 4.9).

Templates (4.3.1): each object is captured on the Lazy Susan from 2 views if it is rotationally
symmetric and 4 otherwise; each view's distant points are cut, the turntable top found, and the
points above it kept. The turntable's known angle puts every view in the object's own frame
(Fig. 5.2's marker frame), so a :class:`TemplateLibrary` also merges an object's views into one
template model, which is what gives a pose in the world.

Recognition (4.3.1, 5.4.1), on one scene cloud: (1) cut distant points, find the table plane,
keep the points above it; (2) split them into Euclidean clusters; (3) normals from 10 nearest
neighbours, voxel downsampling scaled to each candidate object's size; (4) correspondences between
colour-FPFH descriptors of template and scene keypoints (Open3D has no SHOTCOLOR; see
:mod:`pad.core.pointcloud`), grouped into a pose by RANSAC over the correspondences
(:func:`pad.core.pointcloud.ransac_matching`: Open3D's ``registration_ransac_based_on_feature_
matching`` scheme, in numpy because Open3D's threads make it unrepeatable) — plus, since objects
rest on the table, upright poses at a few turns and shifts, refined in the table's plane — each
refined by ICP; (5) hypothesis verification against the scene's depth: a template
point hidden behind something nearer is occluded, not missing, while one with the table visible
*behind* it contradicts the hypothesis. That is what tells a red board from a red block of another
size, and keeps a partly covered board recognisable. Each cluster is explained greedily: the best
verified hypothesis claims its points (points outside its colour mask only on its surface:
beside it they are another object), then every other verified one whose points are still free,
and the search goes on in what is left. Nothing here reads ground truth; the recognizer can and does fail.

Everything is seeded (the plane RANSAC and the feature RANSAC), so the same cloud gives the same
detections.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Callable

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree

from . import pointcloud as pc

__all__ = ["Template", "TemplateLibrary", "Detection", "RecognizerConfig", "recognize",
           "recognize_with_memory", "RecognitionStopped", "SceneMemory", "segment_scene",
           "ObjectPosterior", "calibrate", "manipulated_object", "NOT_DETECTED"]

from .hmm import NOT_DETECTED  # noqa: E402  the one spelling of "not detected"


# --- templates ----------------------------------------------------------------------------------

@dataclass
class Template:
    """One object's template: its views merged in the object frame (origin at the centre of its
    base, z up), with outward normals and colours, and the descriptors' voxel."""

    name: str
    xyz: np.ndarray          # (N, 3) [m] object frame, downsampled to voxel / 2
    rgb: np.ndarray          # (N, 3) uint8
    normals: np.ndarray      # (N, 3) outward
    voxel: float             # [m] keypoint spacing for this object (scaled to its size)
    views: int
    color_hist: np.ndarray   # (COLOR_DIM,) normalised
    symmetric: bool          # looks the same turned about z (one upright hypothesis suffices)
    down: o3d.geometry.PointCloud = field(repr=False, default=None)
    features: o3d.pipelines.registration.Feature = field(repr=False, default=None)

    @property
    def size(self) -> np.ndarray:
        return np.ptp(self.xyz, axis=0)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.xyz.min(0), self.xyz.max(0)

    @cached_property
    def low_top(self) -> float:
        """[m] how low the object can look from above when its tall part is hidden: the 10th
        percentile, over 1 cm cells of its footprint, of the highest point's height (a hammer
        lying down: 2.7 cm, its handle; its head stands 8.8 cm). Computed once a template (13
        of them: 24 ms, which every scan paid before it was cached)."""
        cell = np.floor(self.xyz[:, :2] / 0.01).astype(int)
        _, inv = np.unique(cell, axis=0, return_inverse=True)
        tops = np.full(inv.max() + 1, -np.inf)
        np.maximum.at(tops, inv.ravel(), self.xyz[:, 2])
        return float(np.percentile(tops, 10))


def _estimate_eps(xyz: np.ndarray, k: float = 4.0, floor: float = 0.003) -> float:
    """A clustering radius from the cloud's own spacing: ``k`` × median nearest-neighbour gap."""
    if len(xyz) < 3:
        return floor
    sample = xyz[:: max(1, len(xyz) // 2000)]
    d, _ = cKDTree(xyz).query(sample, k=2)
    return max(floor, k * float(np.median(d[:, 1])))


class TemplateLibrary:
    """The templates of the objects a recognizer knows (4.3.1).

    Add every Lazy Susan view with :meth:`add_view` (the camera's pose and the turntable's, i.e.
    the object's, pose in the world); templates are merged on first use.
    """

    def __init__(self, *, max_range: float = 1.2, min_height: float = 0.004,
                 voxel_per_object: float = 22.0, voxel_lo: float = 0.002,
                 voxel_hi: float = 0.008, seed: int = 0):
        self.max_range, self.min_height, self.seed = max_range, min_height, seed
        self.voxel_per_object, self.voxel_lo, self.voxel_hi = voxel_per_object, voxel_lo, voxel_hi
        self._views: dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}
        self._templates: dict[str, Template] = {}
        self._symmetric: dict[str, bool] = {}

    @property
    def names(self) -> list[str]:
        return list(self._views)

    def __len__(self) -> int:
        return len(self._views)

    def __contains__(self, name: str) -> bool:
        return name in self._views

    def add_view(self, name: str, xyz: np.ndarray, rgb: np.ndarray, T_world_camera: np.ndarray,
                 T_world_object: np.ndarray, *, symmetric: bool | None = None) -> int:
        """Extract the object's points from one Lazy Susan view (``xyz`` camera frame, ``rgb``)
        and keep them in the object frame. Returns the number of points kept; a ValueError if
        nothing stands on the turntable. ``symmetric`` (rotationally symmetric about z) defaults
        to what the view count says (4.3.1: 2 views for a symmetric object, 4 otherwise)."""
        obj, col, _ = pc.extract_above_plane(xyz, rgb, max_range=self.max_range,
                                             min_height=self.min_height, seed=self.seed)
        if len(obj) < 10:
            raise ValueError(f"template view of {name!r}: only {len(obj)} points above the "
                             f"turntable (at least 10 needed)")
        lab = pc.cluster(obj, eps=_estimate_eps(obj), min_points=8)
        if lab.max(initial=-1) < 0:
            raise ValueError(f"template view of {name!r}: no cluster above the turntable")
        # every sizeable cluster is the object (a drill's chuck may part from its body in
        # depth); specks are noise that cleared the plane cut
        sizes = np.bincount(lab[lab >= 0])
        keep = (lab >= 0) & (sizes[np.maximum(lab, 0)] >= max(15, 0.02 * sizes.max()))
        obj, col = obj[keep], col[keep]
        cloud = pc.estimate_normals(pc.to_o3d(obj, col), viewpoint=np.zeros(3))
        T = np.linalg.inv(np.asarray(T_world_object, float)) @ np.asarray(T_world_camera, float)
        cloud.transform(T)
        self._views.setdefault(name, []).append(
            (np.asarray(cloud.points).copy(), col.copy(), np.asarray(cloud.normals).copy()))
        self._templates.pop(name, None)
        if symmetric is not None:
            self._symmetric[name] = bool(symmetric)
        return int(keep.sum())

    def template(self, name: str) -> Template:
        """The merged template of ``name`` (a ValueError listing the known names if unknown)."""
        if name not in self._views:
            raise ValueError(f"no template for {name!r} (known: {', '.join(self.names) or 'none'})")
        if name not in self._templates:
            self._templates[name] = self._merge(name)
        return self._templates[name]

    def templates(self) -> list[Template]:
        return [self.template(n) for n in self.names]

    def _merge(self, name: str) -> Template:
        views = self._views[name]
        xyz = np.vstack([v[0] for v in views])
        rgb = np.vstack([v[1] for v in views])
        nrm = np.vstack([v[2] for v in views])
        voxel = pc.voxel_for(np.ptp(xyz, axis=0), self.voxel_per_object, self.voxel_lo,
                             self.voxel_hi)
        # 4.3.1's protocol: 2 views for a symmetric object, 4 for any other
        sym = self._symmetric.get(name, len(views) <= 2)
        if sym:
            xyz, rgb, nrm = _complete_symmetric(xyz, rgb, nrm, voxel)
        cloud = pc.to_o3d(xyz, rgb, nrm).voxel_down_sample(voxel / 2)
        n = np.asarray(cloud.normals)
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        fx, frgb = pc.from_o3d(cloud)
        down = cloud.voxel_down_sample(voxel)
        down.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(pc.NORMAL_NEIGHBOURS))
        _orient_outward(down, cloud)
        feats = pc.color_fpfh(down, fx, frgb, 5 * voxel, COLOR_WEIGHT)
        hist = np.bincount(pc.color_bins(frgb), minlength=pc.COLOR_DIM).astype(float)
        hist /= hist.sum()
        return Template(name, fx, frgb, n, voxel, len(views), hist, sym, down, feats)

    @classmethod
    def from_views(cls, views, **kw) -> "TemplateLibrary":
        """A library from an iterable of (name, xyz, rgb, T_world_camera, T_world_object)."""
        lib = cls(**kw)
        for name, xyz, rgb, T_wc, T_wo in views:
            lib.add_view(name, xyz, rgb, T_wc, T_wo)
        return lib


#: weight of the colour histogram in the descriptor: as much as one FPFH sub-histogram
COLOR_WEIGHT = 1.0


def _complete_symmetric(xyz: np.ndarray, rgb: np.ndarray, nrm: np.ndarray, voxel: float,
                        turns: int = 12) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Two views are enough for a rotationally symmetric object (4.3.1) because every other
    view looks the same: complete its template by turning the body — the points within its
    main radius (80th percentile of the distance from the axis, + half a voxel) — about the
    vertical axis. What sticks out (a cup's handle) stays where it was seen."""
    c = np.median(xyz[:, :2], axis=0)
    r = np.linalg.norm(xyz[:, :2] - c, axis=1)
    body = r <= np.percentile(r, 80) + voxel / 2
    out_x, out_c, out_n = [xyz], [rgb], [nrm]
    p, col, n = xyz[body], rgb[body], nrm[body]
    for k in range(1, turns):
        a = 2 * np.pi * k / turns
        R = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0, 0, 1.0]])
        q = p.copy()
        q[:, :2] -= c
        out_x.append(q @ R.T + [c[0], c[1], 0.0])
        out_c.append(col)
        out_n.append(n @ R.T)
    return np.vstack(out_x), np.vstack(out_c), np.vstack(out_n)


def _orient_outward(down: o3d.geometry.PointCloud, ref: o3d.geometry.PointCloud) -> None:
    """Flip ``down``'s normals to agree with the nearest oriented normal of ``ref``."""
    tree = cKDTree(np.asarray(ref.points))
    _, i = tree.query(np.asarray(down.points))
    n = np.asarray(down.normals)
    flip = np.einsum("ij,ij->i", n, np.asarray(ref.normals)[i]) < 0
    n[flip] *= -1
    down.normals = o3d.utility.Vector3dVector(n)


# --- detections ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class Detection:
    """A recognised object: its class, pose in the world, and how well the hypothesis held up."""

    name: str
    T_world_object: np.ndarray   # 4×4
    score: float                 # the ranking score (soft count of scene points explained × ratios)
    fitness: float               # share of the template's visible points supported by the scene
    rmse: float                  # [m] RMS distance of the explained scene points to the template
    centroid: np.ndarray         # (3,) world: centroid of the scene points explained
    n_points: int                # scene points explained
    visible: float               # supported / (supported + contradicted) template points
    explained: float             # share of the cluster's same-coloured points near the pose
    cluster: int

    @property
    def position(self) -> np.ndarray:
        return self.T_world_object[:3, 3]


@dataclass(frozen=True)
class RecognizerConfig:
    """Thresholds of :func:`recognize` (lengths in metres)."""

    max_range: float = 1.6          # cut points farther than this from the sensor
    plane_distance: float = 0.006   # table RANSAC inlier distance
    min_height: float = 0.006       # keep points this far above the table (≈ 3.5 σ at 0.9 m)
    max_height: float = 0.45
    cluster_eps: float = 0.008      # Euclidean clustering radius
    min_cluster: int = 20           # points for a cluster to be considered
    sigma: float = 0.002            # depth-noise scale for the soft fit terms
    depth_tolerance: float = 0.005  # |scene − template| along a ray to count as support
    min_visible: float = 0.85       # supported / (supported + contradicted)
    min_fitness: float = 0.25       # supported / template points facing the sensor
    min_explained: float = 0.9      # share of the same-coloured cluster points near the pose
    max_penetration: float = 0.0045 # the base may sink this far into the table (fit bias ~2 mm)
    min_color: float = 0.5          # Bhattacharyya coefficient of the explained colours
    min_points: int = 15            # scene points a detection must explain
    max_per_cluster: int = 3        # searches per cluster, each claiming what it verified
    min_color_presence: float = 0.2 # histogram intersection to try a template on a cluster
    upright_yaws: int = 8           # upright hypotheses for an asymmetric template
    ransac_iterations: int = 20_000


def segment_scene(xyz: np.ndarray, rgb: np.ndarray, config: RecognizerConfig = RecognizerConfig(),
                  seed: int = 0) -> tuple[np.ndarray, pc.Plane]:
    """Steps 1–2 of 4.3.1: a cluster label per scene point (−1: not above the table, or noise)
    and the table plane (camera frame)."""
    xyz = np.asarray(xyz, float)
    near = pc.crop_distant(xyz, config.max_range)
    if near.sum() < 3:
        raise ValueError(f"only {int(near.sum())} scene points within {config.max_range} m")
    plane = pc.find_plane(xyz[near], config.plane_distance, seed=seed, voxel=0.01)
    above = near & pc.above_plane(xyz, plane, config.min_height, config.max_height)
    labels = np.full(len(xyz), -1)
    if above.sum():
        labels[above] = pc.cluster(xyz[above], config.cluster_eps, min_points=10)
    return labels, plane


class _SceneDepth:
    """The scene as seen along each ray from the sensor: directions (x/z, y/z) in a KD-tree,
    with each ray's range, and the points in 3D, to tell supported, occluded and contradicted
    template points."""

    def __init__(self, xyz: np.ndarray):
        front = xyz[:, 2] > 1e-6
        self.xyz = xyz[front]
        self.dirs = self.xyz[:, :2] / self.xyz[:, 2:3]
        self.rng = np.linalg.norm(self.xyz, axis=1)
        self.tree = cKDTree(self.dirs)
        self.tree3 = cKDTree(self.xyz)
        sample = self.dirs[:: max(1, len(self.dirs) // 3000)]
        d, _ = self.tree.query(sample, k=2)
        self.pixel = float(np.median(d[:, 1]))      # the angular pixel pitch [rad]

    def classify(self, p: np.ndarray, tol: float) -> np.ndarray:
        """Per point ``p`` (camera frame): 0 supported (a scene point within ``tol``), −1
        occluded (the scene along its ray is nearer by more than ``tol``), 1 contradicted (the
        scene is seen *behind* it), 2 no data (no return along its ray)."""
        out = np.full(len(p), 2)
        if len(p) == 0:
            return out
        d3, _ = self.tree3.query(p, distance_upper_bound=tol)
        sup = np.isfinite(d3)
        out[sup] = 0
        rest = np.flatnonzero(~sup & (p[:, 2] > 1e-6))
        if len(rest):
            q = p[rest]
            d, i = self.tree.query(q[:, :2] / q[:, 2:3], k=4,
                                   distance_upper_bound=2.0 * self.pixel)
            hit = np.isfinite(d)
            r = np.linalg.norm(q, axis=1)[:, None]
            dr = np.where(hit, self.rng[np.minimum(i, len(self.rng) - 1)] - r, np.nan)
            behind = np.where(hit, dr > tol, True).all(1) & hit.any(1)
            nearer = np.where(hit, dr < -tol, False).any(1)
            # contradicted only if every neighbouring ray sees past the point (a silhouette
            # edge, where some rays hit the object, is no evidence either way)
            out[rest] = np.where(nearer, -1, np.where(behind, 1, 2))
        return out


#: [m] how far beyond a template same-coloured scene points count as the object going on
EXTENSION = 0.03


def _in_front(surface: np.ndarray, q: np.ndarray, pixel: float, tol: float) -> np.ndarray:
    """Which points ``q`` (camera frame) lie in front of the template ``surface`` points along
    their ray (a z-buffer of the surface at two pixel pitches)."""
    cell = 2 * max(pixel, 1e-6)

    def keys(x):
        c = np.floor(x[:, :2] / x[:, 2:3] / cell).astype(np.int64)
        return c[:, 0] * 1_000_003 + c[:, 1]

    ks, rs = keys(surface), np.linalg.norm(surface, axis=1)
    order = np.lexsort((rs, ks))
    ks, rs = ks[order], rs[order]
    first = np.r_[True, ks[1:] != ks[:-1]]
    ks, rs = ks[first], rs[first]                # nearest surface range per cell
    kq = keys(q)
    i = np.clip(np.searchsorted(ks, kq), 0, len(ks) - 1)
    hit = ks[i] == kq
    return hit & (np.linalg.norm(q, axis=1) < rs[i] - tol)


def _self_visible(p: np.ndarray, n: np.ndarray, pixel: float) -> np.ndarray:
    """Indices of template points (camera frame) facing the sensor and nearest along their ray
    (a z-buffer at one pixel pitch)."""
    facing = np.einsum("ij,ij->i", n, p) < 0
    idx = np.flatnonzero(facing & (p[:, 2] > 1e-6))
    if len(idx) == 0:
        return idx
    q = p[idx]
    cells = np.floor(q[:, :2] / q[:, 2:3] / max(pixel, 1e-6)).astype(np.int64)
    key = cells[:, 0] * 1_000_003 + cells[:, 1]
    order = np.lexsort((np.linalg.norm(q, axis=1), key))
    first = np.r_[True, key[order][1:] != key[order][:-1]]
    return idx[order[first]]


def _bhattacharyya(h1: np.ndarray, h2: np.ndarray) -> float:
    s1, s2 = h1.sum(), h2.sum()
    if s1 <= 0 or s2 <= 0:
        return 0.0
    return float(np.sum(np.sqrt(h1 / s1 * h2 / s2)))


def _colour_mask(bins: np.ndarray, template: Template) -> np.ndarray:
    """Scene points whose colour bin the template has (≥ 3 % of its points), with the
    neighbouring hues at the same saturation level, and all grey bins of a template that has any
    grey."""
    have = template.color_hist >= 0.03
    allowed = have.copy()
    H = pc.HUE_BINS
    for b in np.flatnonzero(have[:2 * H]):
        level, hue = divmod(b, H)
        allowed[level * H + (hue - 1) % H] = allowed[level * H + (hue + 1) % H] = True
    if have[2 * H:].any():
        allowed[2 * H:] = True
    return allowed[bins]


@dataclass
class _Hypothesis:
    T: np.ndarray               # camera ← object
    score: float
    fitness: float
    visible: float
    explained: float
    colour: float
    rmse: float
    used: np.ndarray            # indices (into the cluster) of the explained points
    ok: bool


def _verify(T: np.ndarray, t: Template, cl_xyz: np.ndarray, cl_bins: np.ndarray,
            same: np.ndarray, scene: _SceneDepth, cfg: RecognizerConfig,
            plane: pc.Plane | None = None) -> _Hypothesis:
    """Score one pose hypothesis of template ``t`` against the cluster and the scene depth. An
    object cannot sink into the table: the centre of its base (the object frame's origin) must
    not be more than ``max_penetration`` below the ``plane``."""
    R, tr = T[:3, :3], T[:3, 3]
    p, n = t.xyz @ R.T + tr, t.normals @ R.T
    vis = _self_visible(p, n, scene.pixel)
    cls = scene.classify(p[vis], cfg.depth_tolerance)
    sup, con = int((cls == 0).sum()), int((cls == 1).sum())
    visible = sup / max(sup + con, 1)
    fitness = sup / max(len(vis), 1)
    # the scene side: cluster points near the placed template
    tree = cKDTree(p)
    d, _ = tree.query(cl_xyz, distance_upper_bound=4 * t.voxel)
    near = d < 1.5 * t.voxel
    soft = np.exp(-0.5 * (np.where(np.isfinite(d), d, 1.0) / max(cfg.sigma, t.voxel / 2)) ** 2)
    # same-coloured cluster points next to the placed template (within EXTENSION) that it does
    # not explain and that are not in front of it (an occluder is): the object goes on beyond
    # the template — a bigger look-alike
    # (on the surface: within 2.5 σ or 0.6 voxel — the template is sampled at half a voxel)
    on = d < max(2.5 * cfg.sigma, 0.6 * t.voxel)
    ext = np.isfinite(tree.query(cl_xyz, distance_upper_bound=EXTENSION)[0])
    # … beyond the template's box: a face the Lazy Susan saw only at a grazing angle is sparse
    # in the template, and the scene's points on it are no sign of a bigger object (a saw's
    # handle end seen head-on: 593 such points, 'explained' 0.88, in a clean scene)
    cand = np.flatnonzero(same & ext & ~on)
    lo, hi = t.bounds
    loc = (cl_xyz[cand] - tr) @ R
    cand = cand[~np.all((loc >= lo) & (loc <= hi), axis=1)]
    if len(cand):
        front = _in_front(p[vis], cl_xyz[cand], scene.pixel, cfg.depth_tolerance)
        cand = cand[~front]
    e = int((on & same).sum())
    u = len(cand)
    explained = e / max(e + u, 1)
    used = np.flatnonzero(near)
    hist = np.bincount(cl_bins[used], minlength=pc.COLOR_DIM).astype(float)
    colour = _bhattacharyya(hist, t.color_hist)
    rmse = float(np.sqrt(np.mean(d[near] ** 2))) if near.any() else float("inf")
    score = float(soft[same].sum()) * visible * explained * colour
    sinks = plane is not None and plane.height(tr[None])[0] < -cfg.max_penetration
    ok = (not sinks and visible >= cfg.min_visible and fitness >= cfg.min_fitness
          and explained >= cfg.min_explained and colour >= cfg.min_color
          and len(used) >= cfg.min_points)
    return _Hypothesis(T, score, fitness, visible, explained, colour, rmse, used, ok)


def _seen_over(t: Template, T: np.ndarray, c: np.ndarray, z: np.ndarray) -> np.ndarray:
    """``T`` moved in the table's plane so that the centroid of the template's points that
    face the sensor lies over ``c``, the cluster's centroid: the sensor sees an object's near
    side, so the cluster's centroid is not over the object's middle (a 28 cm cereal box seen
    from 45° above: 3 cm off — enough for its upright starts at the right turn to score worse
    than wrong ones, and the box went undetected in a clean scene)."""
    R = T[:3, :3]
    p = t.xyz @ R.T + T[:3, 3]
    seen = np.einsum("ij,ij->i", t.normals @ R.T, p) < 0
    if not seen.any():
        return T
    d = c - p[seen].mean(0)
    out = T.copy()
    out[:3, 3] += d - (d @ z) * z
    return out


def _table_axes(plane: pc.Plane) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x0, y0, z): two axes in the table's plane and its normal, in the camera frame."""
    z = plane.normal
    x0 = np.cross([0.0, 1.0, 0.0], z)
    if np.linalg.norm(x0) < 1e-6:
        x0 = np.cross([1.0, 0.0, 0.0], z)
    x0 /= np.linalg.norm(x0)
    return x0, np.cross(z, x0), z


def _upright(t: Template, a: float, cl_xyz: np.ndarray, plane: pc.Plane) -> np.ndarray:
    """The template upright on the table, turned by ``a`` from the table's x0 axis, over the
    cluster (:func:`_seen_over`)."""
    x0, y0, z = _table_axes(plane)
    c = cl_xyz.mean(0)
    base = c - (plane.height(c[None])[0]) * z          # the centroid dropped onto the table
    mid = np.array([*t.xyz[:, :2].mean(0), 0.0])
    x = np.cos(a) * x0 + np.sin(a) * y0
    T = np.eye(4)
    T[:3, :3] = np.stack([x, np.cross(z, x), z], 1)
    T[:3, 3] = base - T[:3, :3] @ mid
    return _seen_over(t, T, c, z)


def _upright_starts(t: Template, cl_xyz: np.ndarray, plane: pc.Plane,
                    yaws: int) -> list[np.ndarray]:
    """Poses with the template's z along the table normal, turned by ``yaws`` steps (a quarter
    as many, at least one, for a template of a symmetric object: a cup's handle still needs a
    turn), over the cluster (:func:`_upright`)."""
    n = max(1, yaws // 4) if t.symmetric else yaws
    return [_upright(t, 2 * np.pi * k / n, cl_xyz, plane) for k in range(n)]


ELONGATED = 2.0   # a template this many times longer than wide (in the table's plane) …


def _axis_starts(t: Template, cl_xyz: np.ndarray, plane: pc.Plane) -> list[np.ndarray]:
    """… is also started with its long axis along the cluster's (both ways round): the yaw
    grid of :func:`_upright_starts` is up to 22.5° off, and an 18 cm wrench turned that much
    supports so little of the scene that ICP slides it along itself (3 cm off, not verified,
    in a clean scene). Principal axes of the template's and the cluster's points in the plane;
    none if either is not elongated."""
    def axis(xy):
        w, v = np.linalg.eigh(np.cov(xy.T))
        return np.arctan2(v[1, 1], v[0, 1]), np.sqrt(w[1] / max(w[0], 1e-12))

    if len(cl_xyz) < 3:
        return []
    phi_t, ratio_t = axis(t.xyz[:, :2])
    x0, y0, _ = _table_axes(plane)
    c = cl_xyz.mean(0)
    phi_c, ratio_c = axis(np.stack([(cl_xyz - c) @ x0, (cl_xyz - c) @ y0], 1))
    if ratio_t < ELONGATED or ratio_c < ELONGATED:
        return []
    return [_upright(t, a, cl_xyz, plane) for a in (phi_c - phi_t, phi_c - phi_t + np.pi)]


def _icp(t: Template, target: o3d.geometry.PointCloud,
         T: np.ndarray) -> tuple[np.ndarray, float]:
    """Point-to-point ICP within 3 voxels, then point-to-plane with a Tukey loss within 1.2:
    plain point-to-plane slides off a part a few voxels thin, whose normals are noise."""
    src, tgt = np.asarray(t.down.points), np.asarray(target.points)
    tree = cKDTree(tgt)
    T, _, _ = pc.icp(src, tgt, T, 3 * t.voxel, tree=tree)
    T, fit, _ = pc.icp(src, tgt, T, 1.2 * t.voxel, tree=tree,
                       target_normals=np.asarray(target.normals), tukey=t.voxel)
    return T, fit


VERIFIED = 3   # distinct refined poses verified per template and region


def _same_pose(A: np.ndarray, B: np.ndarray, dist: float = 0.005, angle_deg: float = 5.0
               ) -> bool:
    """Two poses within ``dist`` and ``angle_deg`` of each other."""
    cos = (np.trace(A[:3, :3].T @ B[:3, :3]) - 1) / 2
    return (np.linalg.norm(A[:3, 3] - B[:3, 3]) < dist
            and cos > np.cos(np.radians(angle_deg)))


SLIDE = np.linspace(-0.06, 0.06, 25)   # [m] shifts along a long template's axis, 5 mm apart


def _slide(t: Template, T: np.ndarray, scene: _SceneDepth, cfg: RecognizerConfig) -> np.ndarray:
    """Pose ``T`` of a long template moved along its long axis to where the scene's depth
    supports it best (:func:`_start_scores`). Seen along its axis, a long tool's points
    barely pin ICP down that way: a saw with its handle's end towards the camera settled 5 cm
    off and failed verification (visible 0.66) while the pose 5 cm on passed."""
    lo, hi = t.bounds
    long = int(np.argmax(hi[:2] - lo[:2]))
    if hi[long] - lo[long] <= 0.1:
        return T
    cands = [T @ _translation(d * np.eye(3)[long]) for d in SLIDE]
    score = _start_scores(t, cands, scene, cfg.depth_tolerance)
    return cands[int(np.argmax(score))] if max(score) > score[len(SLIDE) // 2] else T


def _hypotheses(t: Template, cl_xyz: np.ndarray, cl_rgb: np.ndarray, cl_bins: np.ndarray,
                same: np.ndarray, anchor: np.ndarray, plane: pc.Plane, scene: _SceneDepth,
                cfg: RecognizerConfig, seed: int, cache: dict) -> _Hypothesis | None:
    """Best verified pose of template ``t`` in a region (its same-coloured points ``same``; the
    upright starts stand over the ``anchor`` points, the seed cluster's). ``cache`` keeps the
    region's downsampled cloud and descriptors per (voxel, colour mask)."""
    pts, col = cl_xyz[same], cl_rgb[same]
    if len(pts) < cfg.min_points:
        return None
    key = (round(t.voxel, 5), len(same), hash(same.tobytes()))
    if key not in cache:
        cloud = pc.to_o3d(pts, col)
        target = cloud.voxel_down_sample(t.voxel)
        feats = None
        if len(target.points) >= 5:
            pc.estimate_normals(target, k=pc.NORMAL_NEIGHBOURS, viewpoint=np.zeros(3))
            if len(target.points) >= 12:
                fx, frgb = pc.from_o3d(cloud.voxel_down_sample(t.voxel / 2))
                feats = pc.color_fpfh(target, fx, frgb, 5 * t.voxel, COLOR_WEIGHT)
        cache[key] = (target, feats)
    target, feats = cache[key]
    if len(target.points) < 5:
        return None
    starts = _upright_starts(t, cl_xyz[anchor], plane, cfg.upright_yaws)
    if np.linalg.norm(cl_xyz[anchor].mean(0) - pts.mean(0)) > 0.01:   # pieces of one object
        starts += _upright_starts(t, pts, plane, cfg.upright_yaws)
    starts += _axis_starts(t, cl_xyz[anchor], plane)
    ransac_T = None
    if feats is not None:
        T_r, fit = pc.ransac_matching(np.asarray(t.down.points), np.asarray(target.points),
                                      np.asarray(t.features.data).T, np.asarray(feats.data).T,
                                      1.5 * t.voxel, seed=int(seed), mutual=False,
                                      iterations=cfg.ransac_iterations)
        if fit > 0:
            ransac_T = T_r
    if len(starts) > 3:
        # a partly hidden object's visible part is not centred on the object: also try the
        # template shifted along its own axes, and keep the three starts the scene's depth
        # supports best (template points seen where they should be, minus points seen through)
        lo, hi = t.bounds
        long = int(np.argmax(hi[:2] - lo[:2]))
        shifts = [np.zeros(3)] + ([s * 0.25 * (hi[long] - lo[long]) * np.eye(3)[long]
                                   for s in (-1, 1)] if hi[long] - lo[long] > 0.04 else [])
        starts = [S @ _translation(d) for S in starts for d in shifts]
        score = _start_scores(t, starts, scene, cfg.depth_tolerance)
        starts = [starts[i] for i in np.argsort(score, kind="stable")[::-1][:3]]
    tgt_xyz = np.asarray(target.points)
    tree = cKDTree(tgt_xyz)
    # upright starts stay on the table (x, y, turn); the RANSAC pose is refined freely and also
    # tried set down on the table
    refined = []
    for T in starts:
        T, fit = _planar_icp(t, tree, tgt_xyz, T, plane)
        refined.append(((T, fit), False))
        slid = _slide(t, T, scene, cfg)
        if slid is not T:       # both: a partly hidden tool can slide onto a neighbour
            refined.append((_planar_icp(t, tree, tgt_xyz, slid, plane), False))
    if ransac_T is not None:
        refined.append((_icp(t, target, ransac_T), True))
    refined.sort(key=lambda r: -r[0][1])
    # verify the best-fitting *different* poses: starts that converged to one pose (a G clamp's
    # yaw step and its axis start) would otherwise crowd out the right one
    distinct: list = []
    for r in refined:
        if not any(_same_pose(r[0][0], q[0][0]) for q in distinct):
            distinct.append(r)
    best = None
    for (T, _), free6 in distinct[:VERIFIED]:
        for T_h in ((T, _rest_on(T, plane)) if free6 else (T,)):
            if T_h is None:
                continue
            h = _verify(T_h, t, cl_xyz, cl_bins, same, scene, cfg, plane)
            if best is None or (h.ok, h.score) > (best.ok, best.score):
                best = h
    return best


def _translation(d: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = d
    return T


def _start_scores(t: Template, starts: list[np.ndarray], scene: _SceneDepth, tol: float
                  ) -> list[float]:
    """How well the scene's depth agrees with template ``t`` at each pose of ``starts``: its
    keypoints that face the sensor and are supported, minus twice those the sensor sees
    through (every start's points classified in one call). The tolerance is twice ``tol``
    (a start is not refined yet; :func:`_slide`'s poses are, and are scored alike), but at
    most half the height of the template's top above its base: a wrench (its top 1.2 cm up)
    placed over bare table was within 1 cm of the table everywhere, so every start over the
    table scored as well as the right one (the true pose 133, twelve wrong ones 157–163) and
    the three kept were all wrong (`pad eval objects --seed 3`'s occluded wrenches)."""
    step = max(1, len(t.down.points) // 300)
    src, nrm = np.asarray(t.down.points)[::step], np.asarray(t.down.normals)[::step]
    pts, owner = [], []
    for k, T in enumerate(starts):
        p = src @ T[:3, :3].T + T[:3, 3]
        p = p[np.einsum("ij,ij->i", nrm @ T[:3, :3].T, p) < 0]
        pts.append(p)
        owner.append(np.full(len(p), k))
    top = float(t.bounds[1][2])          # the object frame's origin is its base's centre
    cls = scene.classify(np.concatenate(pts), min(2 * tol, 0.5 * max(top, tol)))
    owner = np.concatenate(owner)
    good = np.bincount(owner[cls == 0], minlength=len(starts))
    bad = np.bincount(owner[cls == 1], minlength=len(starts))
    return [float(g - 2 * b) for g, b in zip(good, bad)]


def _kabsch_2d(a: np.ndarray, b: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """The rigid 2D motion (angle, R, t) taking points ``a`` (n, 2) onto ``b`` in the least-
    squares sense: Kabsch's rotation in closed form, atan2 of the cross-covariance's
    antisymmetric part over its trace, which is the SVD solution without its reflection, and
    cheaper than the SVD in the planar ICP's inner step, which runs thousands of times a demo."""
    ca, cb = a.mean(0), b.mean(0)
    H = (a - ca).T @ (b - cb)
    ang = float(np.arctan2(H[0, 1] - H[1, 0], H[0, 0] + H[1, 1]))
    c, s = np.cos(ang), np.sin(ang)
    R = np.array([[c, -s], [s, c]])
    return ang, R, cb - R @ ca


def _planar_icp(t: Template, tree: cKDTree, target: np.ndarray, T: np.ndarray,
                plane: pc.Plane, iterations: int = 20) -> tuple[np.ndarray, float]:
    """ICP in the table's plane (x, y and the turn about the normal; the base stays on the
    table): point-to-point correspondences within 3 then 1.2 voxels, a 2D Kabsch step each
    iteration, each half until it converges. The wide half matches every keypoint (the whole
    shape settles the turn), the fine half only those that face the sensor at the current
    pose: the scene holds one side of an object, and the far side's keypoints, matched to the
    near side's points, turned a G clamp started 0.6 cm from its pose in a clean scene to
    visible 0.56, missed (its seen side alone: visible 0.89). Matching only the seen side in
    both halves lost three boards and a screwdriver found before, whose starts were 16° off;
    and a wide half that converged used to end the refinement before the fine half ran.
    Returns (pose, share of all template keypoints with a correspondence within 1.2
    voxels)."""
    z = plane.normal
    ex = np.cross([0.0, 1.0, 0.0], z)
    if np.linalg.norm(ex) < 1e-6:
        ex = np.cross([1.0, 0.0, 0.0], z)
    ex /= np.linalg.norm(ex)
    F2 = np.stack([ex, np.cross(z, ex)], 1)            # the table's x, y axes, camera frame
    src, nrm = np.asarray(t.down.points), np.asarray(t.down.normals)
    T = T.copy()
    for fine in (False, True):
        for _ in range(iterations // 2):
            p = src @ T[:3, :3].T + T[:3, 3]
            if fine:                                                # the seen side
                p = p[np.einsum("ij,ij->i", nrm @ T[:3, :3].T, p) < 0]
            d, i = tree.query(p, distance_upper_bound=(1.2 if fine else 3.0) * t.voxel)
            ok = np.isfinite(d)
            if ok.sum() < 3:
                break
            ang, R2, t2 = _kabsch_2d(p[ok] @ F2, target[i[ok]] @ F2)
            step = np.eye(4)
            step[:3, :3] += F2 @ (R2 - np.eye(2)) @ F2.T
            step[:3, 3] = F2 @ t2
            T = step @ T
            if np.abs(t2).max() < 1e-5 and abs(ang) < 1e-5:
                break
    p = src @ T[:3, :3].T + T[:3, 3]
    d, _ = tree.query(p, distance_upper_bound=1.2 * t.voxel)
    return T, float(np.isfinite(d).mean())


def _rest_on(T: np.ndarray, plane: pc.Plane, max_tilt_deg: float = 15.0) -> np.ndarray | None:
    """The pose ``T`` set down on the table: an upright hypothesis (z within ``max_tilt_deg`` of
    the table normal) levelled and with its base on the plane, keeping x, y and the turn — ICP
    slides a partly hidden cylinder along its axis, the table does not. None if not upright."""
    z = plane.normal
    if np.degrees(np.arccos(np.clip(T[:3, 2] @ z, -1.0, 1.0))) > max_tilt_deg:
        return None
    x = T[:3, 0] - (T[:3, 0] @ z) * z
    if np.linalg.norm(x) < 1e-6:
        return None
    x /= np.linalg.norm(x)
    out = np.eye(4)
    out[:3, :3] = np.stack([x, np.cross(z, x), z], 1)
    out[:3, 3] = T[:3, 3] - plane.height(T[None, :3, 3])[0] * z
    return out


PRIOR_REST = 0.01   # [m] a prior pose's base this near the table plane is an object resting on it

#: [m] neighbourhood radii around a seed cluster (a template takes the smallest that holds it,
#: so templates of similar size share a region and its descriptors)
REACH_LEVELS = (0.07, 0.14, 0.25, 0.5)


def _reach_level(t: Template) -> float:
    need = float(t.size[:2].max()) + 0.02
    return next((r for r in REACH_LEVELS if r >= need), need)


@dataclass(frozen=True)
class SceneMemory:
    """What the last scan of a scene showed, for :func:`recognize_with_memory`: the objects
    resting on the table (class, T_world_object) and the point sets (world frame) that were
    searched with every template and held none of them (clutter, a look-alike, the arm)."""

    resting: tuple[tuple[str, np.ndarray], ...] = ()
    empty: tuple[np.ndarray, ...] = ()


def recognize(scene_xyz: np.ndarray, scene_rgb: np.ndarray, T_world_camera: np.ndarray,
              library: TemplateLibrary, *, seed: int = 0,
              config: RecognizerConfig = RecognizerConfig()) -> list[Detection]:
    """Recognise the library's objects in one scene (``scene_xyz`` (N, 3) camera frame [m],
    ``scene_rgb`` (N, 3) uint8; ``T_world_camera`` 4×4): detections, best score first, with each
    object's pose in the world. An empty list if nothing above the table matches a template."""
    return recognize_with_memory(scene_xyz, scene_rgb, T_world_camera, library, SceneMemory(),
                                 seed=seed, config=config)[0]


class RecognitionStopped(Exception):
    """:func:`recognize_with_memory` was asked to stop (its ``should_stop`` said so) before it
    had searched every cluster: there is no result for the scene."""


def recognize_with_memory(scene_xyz: np.ndarray, scene_rgb: np.ndarray,
                          T_world_camera: np.ndarray, library: TemplateLibrary,
                          memory: SceneMemory, *, seed: int = 0,
                          config: RecognizerConfig = RecognizerConfig(),
                          should_stop: Callable[[], bool] | None = None
                          ) -> tuple[list[Detection], SceneMemory]:
    """:func:`recognize` helped by the last scan's ``memory``; returns the detections and the
    memory for the next scan.

    Each object of ``memory.resting`` is first *confirmed*: its template at that pose, refined
    in the table's plane and verified by the same tests as any hypothesis (:func:`_verify`); a
    confirmed object claims its points. Only a pose resting on the table (its base within
    :data:`PRIOR_REST` of the plane, upright) is confirmed: what is in the hand or on the
    assembly changes from scan to scan. An object that moved, was taken or was never there fails
    the tests and is searched for like any other. A cluster that is the same point set as one of
    ``memory.empty`` (:func:`_same_points`) is not searched again. What is left is searched with
    every template as :func:`recognize` does. (A resting object is re-verified, not re-recognized
    — its class is not compared with the other templates again — so a caller should search
    without a memory now and then: ``SceneMemory()``.)

    ``should_stop``, if given, is asked before each remembered object's confirmation and each
    template's hypotheses (a fraction of a second each; a whole scene takes seconds): when it
    says True, :class:`RecognitionStopped` is raised, and the scene has no result. Asking it
    changes nothing else, so a run that is not stopped gives the same detections."""
    stop = should_stop or (lambda: False)
    xyz = np.asarray(scene_xyz, float)
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise ValueError(f"scene_xyz must have shape (N, 3), got {xyz.shape}")
    rgb = np.asarray(scene_rgb)
    if rgb.shape != xyz.shape:
        raise ValueError(f"scene_rgb shape {rgb.shape} does not match scene_xyz {xyz.shape}")
    T_wc = np.asarray(T_world_camera, float)
    if T_wc.shape != (4, 4):
        raise ValueError(f"T_world_camera must be 4×4, got {T_wc.shape}")
    if len(library) == 0:
        raise ValueError("the template library is empty")
    if len(xyz) < 3:
        return [], SceneMemory()
    labels, plane = segment_scene(xyz, rgb, config, seed)
    if labels.max(initial=-1) < 0:
        return [], SceneMemory()
    scene = _SceneDepth(xyz)
    templates = library.templates()
    sizes = np.bincount(labels[labels >= 0])
    use = (labels >= 0) & (sizes[np.maximum(labels, 0)] >= config.min_cluster)
    members = np.flatnonzero(use)
    P, C, B, L = xyz[members], rgb[members], pc.color_bins(rgb[members]), labels[members]
    free = np.ones(len(P), bool)
    reach = max(_reach_level(t) for t in templates)
    out: list[Detection] = []
    T_cw = np.linalg.inv(T_wc)
    empty: list[np.ndarray] = []       # world frame
    for name, T_wo in memory.resting:
        if name not in library:
            continue
        t, T = library.template(name), T_cw @ np.asarray(T_wo, float)
        if abs(plane.height(T[None, :3, 3])[0]) > PRIOR_REST or _rest_on(T, plane) is None:
            continue    # not resting on the table: in the hand, on the assembly — search it
        if stop():
            raise RecognitionStopped("stopped while confirming the remembered objects")
        found = _confirm(t, T, P, B, free, plane, scene, config)
        if found is not None:
            h, region = found
            labels_used = L[region[h.used]]
            _claim(t, h, region, int(np.bincount(labels_used).argmax()), P, B, T_wc, free,
                   out, config)
    for c in np.argsort(-sizes, kind="stable"):
        if sizes[c] < config.min_cluster:
            break
        for _ in range(config.max_per_cluster):
            seed_pts = free & (L == c)
            if seed_pts.sum() < config.min_cluster:
                break
            seed_world = pc.transform(T_wc, P[seed_pts])
            known = next((E for E in memory.empty if _same_points(seed_world, E)), None)
            if known is not None:       # searched in the last scan, held nothing, unchanged
                empty.append(known)
                break
            # the seed cluster and whatever lies within an object's reach of it: an occluder
            # can split one object into several clusters
            lo_s, hi_s = P[seed_pts].min(0) - reach, P[seed_pts].max(0) + reach
            box = np.flatnonzero(free & np.all((P >= lo_s) & (P <= hi_s), axis=1))
            d_seed = np.full(len(P), np.inf)
            d_seed[box] = cKDTree(P[seed_pts]).query(P[box], distance_upper_bound=reach)[0]
            hist = np.bincount(B[seed_pts], minlength=pc.COLOR_DIM).astype(float)
            hist /= hist.sum()
            top = plane.height(P[seed_pts]).max()
            found: list[tuple[Template, _Hypothesis, np.ndarray]] = []
            cache: dict = {}
            regions: dict = {}
            for k, t in enumerate(templates):
                if np.minimum(hist, t.color_hist).sum() < config.min_color_presence:
                    continue
                region = regions.get(_reach_level(t))
                if region is None:
                    region = regions[_reach_level(t)] = np.flatnonzero(
                        free & (d_seed <= _reach_level(t)))
                same = _colour_mask(B[region], t)
                anchor = same & seed_pts[region]
                if anchor.sum() < config.min_points:
                    continue
                # far too big for what is there (occlusion hides parts, not three quarters; a
                # hand over a hammer's head leaves its handle, so the low part's height counts)
                ext = np.ptp(P[region][same], axis=0).max()
                if t.size.max() > 3 * ext + 0.03 or t.low_top > 2 * top + 0.03:
                    continue
                if stop():
                    raise RecognitionStopped(f"stopped while searching cluster {int(c)}")
                h = _hypotheses(t, P[region], C[region], B[region], same, anchor, plane, scene,
                                config, seed + 1000 * int(c) + k, cache)
                if h is not None and h.ok:
                    found.append((t, h, region))
            if not found:
                empty.append(seed_world)
                break
            # the best claims its points; each other template verified here whose points are
            # still free is another object of the cluster (a hammer merged with a wood planer
            # into one cluster, found in it beside the planer: searched again from the leftover
            # seed, its starts stood over the planer's remains)
            for t, h, region in sorted(found, key=lambda f: -f[1].score):
                if free[region[h.used]].mean() >= STILL_FREE:
                    _claim(t, h, region, int(c), P, B, T_wc, free, out, config)
    dets = _suppress(out, library, T_wc)
    resting = []
    for d in dets:
        T = T_cw @ d.T_world_object
        if abs(plane.height(T[None, :3, 3])[0]) <= PRIOR_REST and _rest_on(T, plane) is not None:
            resting.append((d.name, d.T_world_object))
    return dets, SceneMemory(tuple(resting), tuple(empty))


STILL_FREE = 0.9     # a second object of one search: this share of its points not yet claimed

SAME_SHARE = 0.1      # one point set in two scans: counts differ by at most this share, …
SAME_CENTROID = 0.003 # [m] … centroids by at most this, …
SAME_DISTANCE = 0.006 # [m] … and SAME_NEAR of either's points lie within this of the other's
SAME_NEAR = 0.98      #     (a resting block's two scans in the demo: 0.99–1.0, at 2 mm depth
                      #     noise; a 30-point nut set on a 400-point block adds 7 % of points
                      #     beyond it: test_same_points_tells_a_rescan_from_a_changed_set)


def _same_points(a: np.ndarray, b: np.ndarray) -> bool:
    """Two scans' samplings of the same surfaces: about as many points, each set's points near
    the other's (both ways: a new object on a clutter block adds points the old set lacks)."""
    if abs(len(a) - len(b)) > SAME_SHARE * max(len(a), len(b)):
        return False
    if np.any(np.abs(a.mean(0) - b.mean(0)) > SAME_CENTROID):
        return False
    da, _ = cKDTree(b).query(a, distance_upper_bound=SAME_DISTANCE)
    db, _ = cKDTree(a).query(b, distance_upper_bound=SAME_DISTANCE)
    return bool(np.isfinite(da).mean() >= SAME_NEAR and np.isfinite(db).mean() >= SAME_NEAR)


def _claim(t: Template, h: _Hypothesis, region: np.ndarray, cluster: int, P: np.ndarray,
           B: np.ndarray, T_wc: np.ndarray, free: np.ndarray, out: list[Detection],
           cfg: RecognizerConfig) -> None:
    """Record hypothesis ``h`` of ``t`` as a detection and take its points (``P``, colour bins
    ``B``) out of ``free``."""
    used = region[h.used]
    T_wo = pc.settle(T_wc @ h.T)
    centroid = pc.transform(T_wc, P[used].mean(0, keepdims=True))[0]
    out.append(Detection(t.name, T_wo, round(h.score, 6), round(h.fitness, 9),
                         round(h.rmse, 12), np.round(centroid, 10), len(used),
                         round(h.visible, 9), round(h.explained, 9), cluster))
    # its colours (its colour mask) near the placed template are its own (edges, noise); a
    # point outside them is its own only on its surface (within :func:`_verify`'s "on"): one
    # beside it is another object's (a grey nut under an occluding red board's edge: 3 voxels
    # of the board are 2 cm, the whole nut). A template with any grey allows every grey, so a
    # grey part beside a hammer's head is still taken to 3 voxels
    p = t.xyz @ h.T[:3, :3].T + h.T[:3, 3]
    d, _ = cKDTree(p).query(P, distance_upper_bound=3 * t.voxel)
    on = d < max(2.5 * cfg.sigma, 0.6 * t.voxel)
    free[np.isfinite(d) & (_colour_mask(B, t) | on)] = False


def _confirm(t: Template, T: np.ndarray, P: np.ndarray, B: np.ndarray, free: np.ndarray,
             plane: pc.Plane, scene: _SceneDepth, cfg: RecognizerConfig
             ) -> tuple[_Hypothesis, np.ndarray] | None:
    """Template ``t`` at a prior pose ``T`` (camera ← object): the free points within two
    :data:`EXTENSION` of it are its region (so :func:`_verify` sees any same-coloured surface
    that goes on beyond it), the pose is refined by :func:`_planar_icp` on the region's
    same-coloured points and verified. (hypothesis, region) if it passes, else None."""
    p = t.xyz @ T[:3, :3].T + T[:3, 3]
    lo, hi = p.min(0) - 2 * EXTENSION, p.max(0) + 2 * EXTENSION
    box = np.flatnonzero(free & np.all((P >= lo) & (P <= hi), axis=1))
    if len(box) < cfg.min_points:
        return None
    d, _ = cKDTree(p).query(P[box], distance_upper_bound=2 * EXTENSION)
    region = box[np.isfinite(d)]
    same = _colour_mask(B[region], t)
    if same.sum() < cfg.min_points:
        return None
    target = P[region][same]
    T = _planar_icp(t, cKDTree(target), target, T, plane)[0]
    h = _verify(T, t, P[region], B[region], same, scene, cfg, plane)
    return (h, region) if h.ok else None


def _suppress(dets: list[Detection], library: TemplateLibrary, T_wc: np.ndarray
              ) -> list[Detection]:
    """Non-maximum suppression across clusters: a detection whose template, placed, lies mostly
    (≥ 50 % of its points) within two voxels of a better detection's template, and whose
    template's colours are mostly (≥ 50 %) that one's, is a piece of that object (a drill's
    chuck is not a nut; a grey nut under a red board's edge is a nut)."""
    dets = sorted(dets, key=lambda d: -d.score)
    kept: list[tuple[Detection, cKDTree, float, np.ndarray]] = []   # …, voxel, colour mask
    for d in dets:
        t = library.template(d.name)
        p = pc.transform(d.T_world_object, t.xyz)
        inside = False
        for k, tree, v, allowed in kept:
            if t.color_hist[allowed].sum() < 0.5:
                continue    # mostly not its colours: not a piece of it (a grey nut by a red board)
            dist, _ = tree.query(p, distance_upper_bound=2 * max(v, t.voxel))
            if np.isfinite(dist).mean() >= 0.5:
                inside = True
                break
        if not inside:
            kept.append((d, cKDTree(p), t.voxel, _colour_mask(np.arange(pc.COLOR_DIM), t)))
    return [k[0] for k in kept]


# --- calibration for the Bayesian model (Eq. 3.4, 4.9) -------------------------------------------

@dataclass(frozen=True)
class ObjectPosterior:
    """P(O_i | ψ_o): row j is the distribution over the true object O_i when the recognizer
    decided ``decisions[j]`` (rows sum to 1)."""

    classes: tuple[str, ...]     # the true objects O_i (columns)
    decisions: tuple[str, ...]   # the recognizer's decisions ψ_o (rows); may include NOT_DETECTED
    P: np.ndarray                # (len(decisions), len(classes))

    def posterior(self, decision: str | None) -> np.ndarray:
        """The P(O_i | ψ_o = ``decision``) vector over :attr:`classes` (None = not detected)."""
        d = NOT_DETECTED if decision is None else decision
        if d not in self.decisions:
            raise ValueError(f"decision {d!r} is not one of {', '.join(self.decisions)}")
        return self.P[self.decisions.index(d)].copy()


def calibrate(confusion: np.ndarray, classes, decisions=None, alpha: float = 1.0
              ) -> ObjectPosterior:
    """P(O | ψ_o) from a measured confusion matrix (rows: true object, columns: decision —
    ``classes`` and optionally a last :data:`NOT_DETECTED` column) with Laplace smoothing
    ``alpha``: P(O_i | ψ_o = j) = (C_ij + α) / Σ_i (C_ij + α), i.e. Bayes with the evaluation's
    class frequencies as the prior."""
    C = np.asarray(confusion, float)
    classes = tuple(classes)
    if C.ndim != 2 or C.shape[0] != len(classes):
        raise ValueError(f"confusion must have one row per class ({len(classes)}), got {C.shape}")
    if decisions is None:
        if C.shape[1] == len(classes):
            decisions = classes
        elif C.shape[1] == len(classes) + 1:
            decisions = classes + (NOT_DETECTED,)
        else:
            raise ValueError(f"confusion has {C.shape[1]} columns; expected {len(classes)} or "
                             f"{len(classes) + 1} (with '{NOT_DETECTED}')")
    decisions = tuple(decisions)
    if C.shape[1] != len(decisions):
        raise ValueError(f"confusion has {C.shape[1]} columns but {len(decisions)} decisions")
    if (C < 0).any():
        raise ValueError("confusion counts must be ≥ 0")
    if alpha < 0:
        raise ValueError(f"alpha must be ≥ 0, got {alpha}")
    M = C.T + alpha                                  # (decisions, classes)
    s = M.sum(1, keepdims=True)
    P = np.divide(M, s, out=np.full_like(M, 1.0 / len(classes)), where=s > 0)
    return ObjectPosterior(classes, decisions, P)


def manipulated_object(detections: list[Detection], hand_xyz, max_distance: float | None = None
                       ) -> Detection | None:
    """The detection nearest the hand (world frame): the object being manipulated (3.4.1).
    None if there are no detections or the nearest is farther than ``max_distance`` [m]."""
    if not detections:
        return None
    h = np.asarray(hand_xyz, float).reshape(3)
    d = [float(np.linalg.norm(det.centroid - h)) for det in detections]
    i = int(np.argmin(d))
    if max_distance is not None and d[i] > max_distance:
        return None
    return detections[i]
