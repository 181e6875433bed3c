"""Point-cloud helpers on numpy arrays, over Open3D: the steps shared by 3D object recognition
(3.3.1, 4.3.1, 5.4.1) and assembly-state registration (5.3.1).

The recognition pipeline of 4.3.1 is: cut the distant points, find the top surface of the table /
Lazy Susan and keep only the points above it, compute normals from the 10 nearest neighbours,
downsample with a density scaled to the object's size, describe keypoints by a colour 3D
descriptor, match, and group correspondences into poses. This module gives each step as a pure
function on ``(N, 3)`` float arrays (metres) and ``(N, 3)`` uint8 colours.

Descriptor. The dissertation used SHOTCOLOR (CSHOT, Tombari et al. 2011) from PCL. Open3D has no
SHOT, and PCL has no maintained Python binding, so :func:`color_fpfh` uses Open3D's FPFH (Rusu et
al. 2009, the descriptor 5.3.1 itself uses for registration) and concatenates a per-keypoint
colour histogram over the same support radius — the same construction as CSHOT, which appends a
colour histogram to the shape histogram of each support region.

Repeatability. Open3D's multi-threaded ``segment_plane``, ``registration_icp`` and
``registration_ransac_based_on_feature_matching`` let threads race or sum in a varying order, so
a seed does not make them repeat (measured: 2 runs in 8 of the same RANSAC call differed). The
plane RANSAC (:func:`find_plane`), ICP (:func:`icp`) and feature RANSAC (:func:`ransac_matching`)
here are numpy, seeded, and their poses rounded below float noise (:func:`settle`): the same
input and seed give the same output. Open3D still does the deterministic per-point work
(voxel grids, normals, FPFH, DBSCAN).
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import open3d as o3d
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

__all__ = [
    "Plane", "to_o3d", "from_o3d", "transform", "crop_distant", "find_plane", "above_plane",
    "extract_above_plane", "cluster", "cluster_dense", "estimate_normals", "voxel_for",
    "downsample", "fpfh", "color_histograms", "color_fpfh", "color_bins", "rgb_to_hsv", "settle",
    "icp", "ransac_matching",
]

# Open3D warns on stdout (e.g. "too few correspondences after mutual filter, fall back"): the
# results say what went wrong, so keep it to errors
o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)

#: normals from the 10 nearest neighbours (4.3.1)
NORMAL_NEIGHBOURS = 10


# --- conversion ---------------------------------------------------------------------------------

def to_o3d(xyz: np.ndarray, rgb: np.ndarray | None = None,
           normals: np.ndarray | None = None) -> o3d.geometry.PointCloud:
    """An Open3D cloud from ``xyz`` (N, 3) [m], optional ``rgb`` (N, 3) uint8 and normals."""
    xyz = np.asarray(xyz, dtype=np.float64)
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise ValueError(f"xyz must have shape (N, 3), got {xyz.shape}")
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    if rgb is not None:
        rgb = np.asarray(rgb)
        if rgb.shape != xyz.shape:
            raise ValueError(f"rgb shape {rgb.shape} does not match xyz shape {xyz.shape}")
        pcd.colors = o3d.utility.Vector3dVector(rgb.astype(np.float64) / 255.0)
    if normals is not None:
        pcd.normals = o3d.utility.Vector3dVector(np.asarray(normals, dtype=np.float64))
    return pcd


def from_o3d(pcd: o3d.geometry.PointCloud) -> tuple[np.ndarray, np.ndarray | None]:
    """(xyz (N, 3) float64, rgb (N, 3) uint8 or None) of an Open3D cloud."""
    xyz = np.asarray(pcd.points, dtype=np.float64).copy()
    rgb = (np.clip(np.asarray(pcd.colors) * 255.0 + 0.5, 0, 255).astype(np.uint8)
           if pcd.has_colors() else None)
    return xyz, rgb


def transform(T: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    """Points ``xyz`` (N, 3) mapped by the 4×4 rigid transform ``T``."""
    T = np.asarray(T, float)
    return np.asarray(xyz, float) @ T[:3, :3].T + T[:3, 3]


def settle(T: np.ndarray) -> np.ndarray:
    """``T`` rounded to 1e-10 (m, and rotation entries) and its rotation re-orthonormalised:
    Open3D's multi-threaded ICP sums in a varying order, so repeated runs differ by ~1e-17;
    rounding makes the same seed give the identical matrix."""
    T = np.round(np.asarray(T, float), 10)
    U, _, Vt = np.linalg.svd(T[:3, :3])
    out = np.eye(4)
    out[:3, :3] = U @ Vt
    out[:3, 3] = T[:3, 3]
    return out


# --- extraction (4.3.1: distant points cut, plane found, points above kept) ---------------------

def crop_distant(xyz: np.ndarray, max_range: float, min_range: float = 0.0) -> np.ndarray:
    """Boolean mask of the points (camera frame) whose distance from the sensor is within range."""
    if max_range <= min_range:
        raise ValueError(f"max_range {max_range} must exceed min_range {min_range}")
    r = np.linalg.norm(np.asarray(xyz, float), axis=1)
    return (r >= min_range) & (r <= max_range)


@dataclass(frozen=True)
class Plane:
    """``n · p + d = 0`` with the unit normal ``n`` pointing to the sensor's side of the plane."""

    normal: np.ndarray   # (3,)
    d: float
    inliers: int         # points within the RANSAC threshold

    def height(self, xyz: np.ndarray) -> np.ndarray:
        """Signed distance [m] of each point above the plane (positive on the sensor's side)."""
        return np.asarray(xyz, float) @ self.normal + self.d


def find_plane(xyz: np.ndarray, distance: float = 0.004, seed: int = 0, iterations: int = 200,
               voxel: float = 0.005, viewpoint=(0.0, 0.0, 0.0), method: str = "numpy") -> Plane:
    """The dominant plane (the table or Lazy Susan top) by RANSAC, seeded, then refitted by least
    squares to its inliers.

    The cloud is voxel-downsampled to ``voxel`` first (the plane fit does not need every pixel);
    the normal is oriented toward ``viewpoint`` (the sensor, at the camera-frame origin).
    ``method="open3d"`` uses ``PointCloud.segment_plane``; its multi-threaded RANSAC lets threads
    race for the best model, so a seed does not make it repeatable — the default is the same
    RANSAC in numpy, which a seed does.
    """
    xyz = np.asarray(xyz, float)
    if len(xyz) < 3:
        raise ValueError(f"a plane needs at least 3 points, got {len(xyz)}")
    pcd = to_o3d(xyz)
    if voxel > 0:
        pcd = pcd.voxel_down_sample(voxel)
    pts = np.asarray(pcd.points)
    if len(pts) < 3:
        raise ValueError(f"only {len(pts)} points left after {voxel} m downsampling")
    if method == "open3d":
        o3d.utility.random.seed(int(seed))
        coeffs, _ = pcd.segment_plane(distance_threshold=distance, ransac_n=3,
                                      num_iterations=iterations)
        n, d = np.asarray(coeffs[:3], float), float(coeffs[3])
    elif method == "numpy":
        rng = np.random.default_rng(seed)
        score_on = pts if len(pts) <= 5000 else pts[rng.choice(len(pts), 5000, replace=False)]
        n, d = _ransac_plane(score_on, distance, rng, iterations)
    else:
        raise ValueError(f"method {method!r} is not 'numpy' or 'open3d'")
    scale = np.linalg.norm(n)
    n, d = n / scale, d / scale
    inl = np.abs(pts @ n + d) < distance
    if inl.sum() >= 3:                       # least-squares refit to the inliers
        c = pts[inl].mean(0)
        _, _, Vt = np.linalg.svd(pts[inl] - c, full_matrices=False)
        n_ls = Vt[2] * (1 if Vt[2] @ n >= 0 else -1)
        n, d = n_ls, float(-n_ls @ c)
        inl = np.abs(pts @ n + d) < distance
    if np.dot(n, np.asarray(viewpoint, float)) + d < 0:
        n, d = -n, -d
    return Plane(n, float(d), int(inl.sum()))


def _ransac_plane(pts: np.ndarray, distance: float, rng: np.random.Generator,
                  iterations: int, chunk: int = 50) -> tuple[np.ndarray, float]:
    """Plain RANSAC: the plane through 3 random points with the most inliers."""
    best_n, best_d, best = np.array([0.0, 0.0, 1.0]), 0.0, -1
    sample = rng.integers(0, len(pts), (iterations, 3))
    for s in range(0, iterations, chunk):
        a, b, c = (pts[sample[s:s + chunk, k]] for k in range(3))
        n = np.cross(b - a, c - a)
        norm = np.linalg.norm(n, axis=1)
        ok = norm > 1e-12
        n = n[ok] / norm[ok, None]
        d = -np.einsum("ij,ij->i", n, a[ok])
        counts = (np.abs(pts @ n.T + d) < distance).sum(0)
        if len(counts) and counts.max() > best:
            k = int(np.argmax(counts))
            best, best_n, best_d = int(counts[k]), n[k], float(d[k])
    return best_n, best_d


def above_plane(xyz: np.ndarray, plane: Plane, min_height: float = 0.005,
                max_height: float = 0.5) -> np.ndarray:
    """Boolean mask of the points between ``min_height`` and ``max_height`` above ``plane``."""
    h = plane.height(xyz)
    return (h > min_height) & (h < max_height)


def extract_above_plane(xyz: np.ndarray, rgb: np.ndarray | None = None, *, max_range: float = 1.5,
                        plane_distance: float = 0.004, min_height: float = 0.005,
                        max_height: float = 0.5, seed: int = 0
                        ) -> tuple[np.ndarray, np.ndarray | None, Plane]:
    """4.3.1's extraction: cut points beyond ``max_range``, find the supporting plane, keep what
    is above it. Returns (xyz, rgb, plane) in the input (camera) frame."""
    xyz = np.asarray(xyz, float)
    if len(xyz) == 0:
        raise ValueError("the cloud is empty")
    near = crop_distant(xyz, max_range)
    if near.sum() < 3:
        raise ValueError(f"only {int(near.sum())} points within {max_range} m of the sensor")
    plane = find_plane(xyz[near], plane_distance, seed=seed)
    keep = near & above_plane(xyz, plane, min_height, max_height)
    return xyz[keep], (None if rgb is None else np.asarray(rgb)[keep]), plane


def cluster(xyz: np.ndarray, eps: float = 0.008, min_points: int = 15) -> np.ndarray:
    """Euclidean clustering (Open3D DBSCAN, deterministic): a label per point, -1 for noise,
    clusters numbered by decreasing size."""
    xyz = np.asarray(xyz, float)
    if len(xyz) == 0:
        return np.zeros(0, int)
    return _by_size(np.asarray(to_o3d(xyz).cluster_dbscan(eps=eps, min_points=min_points,
                                                          print_progress=False), int))


def _by_size(labels: np.ndarray) -> np.ndarray:
    """Cluster labels renumbered by decreasing size (stable), −1 kept."""
    if labels.max(initial=-1) < 0:
        return labels
    counts = np.bincount(labels[labels >= 0])
    order = np.argsort(-counts, kind="stable")
    remap = np.full(len(counts), -1)
    remap[order] = np.arange(len(counts))
    return np.where(labels >= 0, remap[np.maximum(labels, 0)], -1)


def cluster_dense(xyz: np.ndarray, eps: float, min_points: int) -> np.ndarray:
    """The labels of :func:`cluster` (DBSCAN) for a cloud many points deep within ``eps`` (a
    fused 1 mm scan at 6 mm: ~110 neighbours a point, where Open3D's DBSCAN is slow; ``pad
    bench registration`` times both), from a grid of eps/4 cells instead of every point's
    neighbours.

    A point is core if the cells whose every point is within ``eps`` of its cell's hold
    ``min_points`` points (itself included, as Open3D counts), else by its exact count. Core
    points in two such cells are linked without looking at them; what those sure links leave
    apart is linked point by point, from the core points outside the largest component (every
    link between two components has an end there). Border points go, as in Open3D's DBSCAN, to
    the first cluster it creates (visiting points in order) with a core point within ``eps``;
    neighbours are those closer than ``eps``, as Open3D's. The labels are then :func:`cluster`'s
    (up to rounding at exactly ``eps``). The work grows with the points outside the largest
    component: for a cloud of many similar pieces use :func:`cluster`. Written here because
    neither Open3D's nor scikit-learn's DBSCAN exploits the density."""
    xyz = np.asarray(xyz, float)
    if len(xyz) == 0:
        return np.zeros(0, int)
    s = eps / 4
    c = np.floor(xyz / s).astype(np.int64)
    c -= c.min(0) - 3
    dims = c.max(0) + 4
    ukey, inv, cnt = np.unique(np.ravel_multi_index(c.T, dims), return_inverse=True,
                               return_counts=True)
    inv = inv.ravel()
    cell = np.stack(np.unravel_index(ukey, dims), 1)
    r = np.arange(-2, 3)
    d = np.stack(np.meshgrid(r, r, r, indexing="ij"), -1).reshape(-1, 3)
    sure = ((np.abs(d) + 1) ** 2).sum(1) * s * s < eps * eps     # every pair within eps

    within = np.zeros(len(ukey), np.int64)
    links = []
    for off in d[sure]:                     # each cell's neighbour at off (−1: none there)
        k = np.ravel_multi_index((cell + off).T, dims)
        j = np.minimum(np.searchsorted(ukey, k), len(ukey) - 1)
        ok = ukey[j] == k
        within[ok] += cnt[j[ok]]
        links.append(np.stack([np.flatnonzero(ok), j[ok]], 1))
    core = within[inv] >= min_points
    inside = np.nextafter(eps, 0)        # Open3D's radius is strict: neighbours closer than eps
    unsure = np.flatnonzero(~core)
    if len(unsure):
        core[unsure] = (cKDTree(xyz).query_ball_point(xyz[unsure], inside, return_length=True)
                        >= min_points)
    if not core.any():
        return np.full(len(xyz), -1)
    has_core = np.bincount(inv[core], minlength=len(ukey)) > 0
    links = np.vstack(links)
    links = links[has_core[links[:, 0]] & has_core[links[:, 1]]]

    def components(e: np.ndarray) -> np.ndarray:
        g = coo_matrix((np.ones(len(e), np.int8), (e[:, 0], e[:, 1])), shape=(len(ukey),) * 2)
        return connected_components(g, directed=False)[1]

    comp = components(links)
    # what the sure links leave apart, point by point: the core points outside the largest
    # component and their core neighbours (any link between two components has an end there)
    ci = np.flatnonzero(core)
    core_tree = cKDTree(xyz[ci])
    big = np.bincount(comp[inv[ci]]).argmax()
    out = ci[comp[inv[ci]] != big]
    if len(out):
        near = cKDTree(xyz[out]).sparse_distance_matrix(core_tree, inside, output_type="ndarray")
        e = np.stack([inv[out[near["i"]]], inv[ci[near["j"]]]], 1)
        e = e[comp[e[:, 0]] != comp[e[:, 1]]]
        if len(e):
            comp = components(np.vstack([links, e]))
    # clusters numbered as DBSCAN creates them, by their first core point; a border point
    # takes the first-created cluster with a core point within eps, as DBSCAN gives it
    first = np.full(comp.max() + 1, len(xyz))
    np.minimum.at(first, comp[inv[ci]], ci)
    rank = np.argsort(np.argsort(first, kind="stable"), kind="stable")
    labels = np.full(len(xyz), -1)
    labels[ci] = rank[comp[inv[ci]]]
    border = np.flatnonzero(~core)
    if len(border):
        for b, nbs in zip(border, core_tree.query_ball_point(xyz[border], inside)):
            if nbs:
                labels[b] = labels[ci[nbs]].min()
    return _by_size(labels)


# --- normals, density, descriptors --------------------------------------------------------------

def estimate_normals(pcd: o3d.geometry.PointCloud, k: int = NORMAL_NEIGHBOURS,
                     viewpoint=None) -> o3d.geometry.PointCloud:
    """Normals from the ``k`` nearest neighbours (4.3.1 uses 10), oriented toward ``viewpoint``
    (a sensor position) if given, else toward +z (up, for a cloud in a table-aligned frame)."""
    if len(pcd.points) < 3:
        raise ValueError(f"normals need at least 3 points, got {len(pcd.points)}")
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(knn=int(k)))
    if viewpoint is not None:
        pcd.orient_normals_towards_camera_location(np.asarray(viewpoint, float))
    else:
        pcd.orient_normals_to_align_with_direction(np.array([0.0, 0.0, 1.0]))
    return pcd


def voxel_for(size: float | np.ndarray, per_object: float = 25.0, lo: float = 0.0015,
              hi: float = 0.008) -> float:
    """Downsampling voxel [m] scaled to an object of extent ``size`` (its bounding-box diagonal,
    or the box itself): about ``per_object`` voxels across it, clamped to [``lo``, ``hi``].
    4.3.1 / 5.4.1: small objects need a denser sampling to keep enough keypoints."""
    s = float(np.linalg.norm(size)) if np.ndim(size) else float(size)
    if s <= 0:
        raise ValueError(f"object size must be > 0, got {s}")
    return float(np.clip(s / per_object, lo, hi))


def downsample(pcd: o3d.geometry.PointCloud, voxel: float) -> o3d.geometry.PointCloud:
    """Voxel-grid downsampling (points, colours and normals averaged per voxel)."""
    if voxel <= 0:
        raise ValueError(f"voxel must be > 0, got {voxel}")
    return pcd.voxel_down_sample(float(voxel))


def fpfh(pcd: o3d.geometry.PointCloud, radius: float, max_nn: int = 100) -> np.ndarray:
    """FPFH (33 bins, each of the three sub-histograms summing to 100) per point: (N, 33)."""
    if not pcd.has_normals():
        raise ValueError("FPFH needs normals: call estimate_normals first")
    f = o3d.pipelines.registration.compute_fpfh_feature(
        pcd, o3d.geometry.KDTreeSearchParamHybrid(radius=float(radius), max_nn=int(max_nn)))
    return np.asarray(f.data).T.copy()


# --- ICP (numpy: Open3D's multi-threaded ICP can take a different path on the same input) ------

def _rodrigues(w: np.ndarray) -> np.ndarray:
    a = float(np.linalg.norm(w))
    if a < 1e-15:
        return np.eye(3)
    k = w / a
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K


def icp(source: np.ndarray, target: np.ndarray, T: np.ndarray, max_distance: float, *,
        target_normals: np.ndarray | None = None, tree: cKDTree | None = None,
        iterations: int = 30, tukey: float | None = None, tol: float = 1e-5
        ) -> tuple[np.ndarray, float, float]:
    """Rigid ICP of ``source`` (N, 3) onto ``target`` (M, 3) from the 4×4 ``T``: nearest
    neighbours within ``max_distance``; point-to-plane (Gauss–Newton on the linearised
    rotation) when ``target_normals`` are given, else point-to-point (Kabsch); an optional
    Tukey loss of width ``tukey`` [m]. Deterministic. Returns (T, fitness = share of source
    points with a correspondence, inlier RMSE [m])."""
    src = np.asarray(source, float)
    tgt = np.asarray(target, float)
    tree = tree or cKDTree(tgt)
    normals = None if target_normals is None else np.asarray(target_normals, float)
    T = np.asarray(T, float).copy()
    fit, rmse = 0.0, 0.0
    last = (-1.0, -1.0)
    for _ in range(int(iterations)):
        p = src @ T[:3, :3].T + T[:3, 3]
        d, j = tree.query(p, distance_upper_bound=max_distance)
        ok = np.isfinite(d)
        if ok.sum() < 6:
            break
        # Open3D's criterion: stop once the inlier share and RMSE have settled
        now = (float(ok.mean()), float(np.sqrt(np.mean(d[ok] ** 2))))
        if abs(now[0] - last[0]) < 1e-6 and abs(now[1] - last[1]) < 1e-3 * max(now[1], 1e-9):
            break
        last = now
        p, q = p[ok], tgt[j[ok]]
        if target_normals is None:
            if tukey is None:
                cp, cq = p.mean(0), q.mean(0)
                H = (p - cp).T @ (q - cq)
            else:
                w = np.clip(1 - (d[ok] / tukey) ** 2, 0, 1) ** 2
                cp, cq = w @ p / w.sum(), w @ q / w.sum()
                H = ((p - cp) * w[:, None]).T @ (q - cq)
            U, _, Vt = np.linalg.svd(H)
            D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
            R = Vt.T @ D @ U.T
            step = np.eye(4)
            step[:3, :3], step[:3, 3] = R, cq - R @ cp
        else:
            n = normals[j[ok]]
            r = np.einsum("ij,ij->i", n, p - q)
            J = np.empty((len(r), 6))
            J[:, 0] = p[:, 1] * n[:, 2] - p[:, 2] * n[:, 1]       # p × n, written out: np.cross
            J[:, 1] = p[:, 2] * n[:, 0] - p[:, 0] * n[:, 2]       # costs more than the solve
            J[:, 2] = p[:, 0] * n[:, 1] - p[:, 1] * n[:, 0]
            J[:, 3:] = n
            Jw = J if tukey is None else J * (np.clip(1 - (r / tukey) ** 2, 0, 1) ** 2)[:, None]
            x = np.linalg.solve(Jw.T @ J + 1e-12 * np.eye(6), -(Jw.T @ r))
            step = np.eye(4)
            step[:3, :3] = _rodrigues(x[:3])
            step[:3, 3] = x[3:]
        T = step @ T
        if np.abs(step[:3, 3]).max() < tol and np.abs(step[:3, :3] - np.eye(3)).max() < tol:
            break
    p = src @ T[:3, :3].T + T[:3, 3]
    d, _ = tree.query(p, distance_upper_bound=max_distance)
    ok = np.isfinite(d)
    if ok.any():
        fit, rmse = float(ok.mean()), float(np.sqrt(np.mean(d[ok] ** 2)))
    return settle(T), round(fit, 9), round(rmse, 12)


def _kabsch_batch(P: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rigid (R, t) batches mapping P (B, k, 3) onto Q (B, k, 3) in the least-squares sense."""
    cp, cq = P.mean(1, keepdims=True), Q.mean(1, keepdims=True)
    H = np.einsum("bki,bkj->bij", P - cp, Q - cq)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.einsum("bji,bkj->bik", Vt, U)))
    D = np.tile(np.eye(3), (len(P), 1, 1))
    D[:, 2, 2] = d
    R = np.einsum("bji,bjk,bkl->bil", Vt, D, np.transpose(U, (0, 2, 1)))
    t = cq[:, 0] - np.einsum("bij,bj->bi", R, cp[:, 0])
    return R, t


def ransac_matching(source: np.ndarray, target: np.ndarray, source_features: np.ndarray,
                    target_features: np.ndarray, max_distance: float, *, seed: int = 0,
                    iterations: int = 20000, edge_ratio: float = 0.9, mutual: bool = True,
                    batch: int = 500, confidence: float = 0.999, verify: int = 5
                    ) -> tuple[np.ndarray, float]:
    """RANSAC pose from descriptor correspondences (the SAC-IA / Open3D
    ``registration_ransac_based_on_feature_matching`` scheme), in numpy and seeded: each
    source keypoint is matched to its nearest target descriptor (kept if mutual, unless fewer
    than a fifth are), three correspondences give a pose (Kabsch) if their edge lengths agree
    within ``edge_ratio`` and they land within ``max_distance``; of each batch the ``verify``
    poses that bring most correspondences within ``max_distance`` are scored by their fitness
    (share of source points with a target point within ``max_distance``) and the fittest wins;
    it stops once ``confidence`` says a better pose is unlikely. Open3D's own multi-threaded
    version lets threads race, so the same seed can give another pose. Returns (4×4, fitness).
    """
    src, tgt = np.asarray(source, float), np.asarray(target, float)
    fs, ft = np.asarray(source_features, float), np.asarray(target_features, float)
    T = np.eye(4)
    if len(src) < 3 or len(tgt) < 3:
        return T, 0.0
    _, j = cKDTree(ft).query(fs)
    pairs = np.stack([np.arange(len(src)), j], 1)
    if mutual:
        _, back = cKDTree(fs).query(ft)
        m = pairs[back[pairs[:, 1]] == pairs[:, 0]]
        if len(m) >= max(30, 0.2 * len(pairs)):
            pairs = m
    if len(pairs) < 3:
        return T, 0.0
    S, Q = src[pairs[:, 0]], tgt[pairs[:, 1]]
    tree = cKDTree(tgt)
    rng = np.random.default_rng(seed)
    best, best_fit, best_w = None, -1.0, 0.0
    for start in range(0, int(iterations), batch):
        k = min(batch, int(iterations) - start)
        idx = rng.integers(0, len(pairs), (k, 3))
        ok = (idx[:, 0] != idx[:, 1]) & (idx[:, 1] != idx[:, 2]) & (idx[:, 0] != idx[:, 2])
        P3, Q3 = S[idx], Q[idx]
        for a, b in ((0, 1), (1, 2), (0, 2)):
            ls = np.linalg.norm(P3[:, a] - P3[:, b], axis=1)
            lt = np.linalg.norm(Q3[:, a] - Q3[:, b], axis=1)
            ok &= (np.minimum(ls, lt) >= edge_ratio * np.maximum(ls, lt)) & (ls > 1e-9)
        if ok.any():
            R, t = _kabsch_batch(P3[ok], Q3[ok])
            land = np.linalg.norm(np.einsum("bij,bkj->bki", R, P3[ok]) + t[:, None] - Q3[ok],
                                  axis=2).max(1) < max_distance
            if land.any():
                R, t = R[land], t[land]
                moved = np.einsum("bij,nj->bni", R, S) + t[:, None]
                counts = (np.linalg.norm(moved - Q[None], axis=2) < max_distance).sum(1)
                for i in np.argsort(-counts, kind="stable")[:verify]:
                    d, _ = tree.query(src @ R[i].T + t[i], distance_upper_bound=max_distance)
                    fit = float(np.isfinite(d).mean())
                    if fit > best_fit:
                        best_fit, best, best_w = fit, (R[i], t[i]), counts[i] / len(pairs)
        if best_w >= 1 or (best_w > 0 and start + k >= np.log(1 - confidence)
                           / np.log(1 - best_w ** 3)):
            break
    if best is None:
        return T, 0.0
    T[:3, :3], T[:3, 3] = best
    return settle(T), round(best_fit, 9)


def rgb_to_hsv(rgb: np.ndarray) -> np.ndarray:
    """(N, 3) uint8 RGB → (N, 3) float HSV in [0, 1]."""
    c = np.asarray(rgb, float) / 255.0
    mx, mn = c.max(1), c.min(1)
    delta = mx - mn
    h = np.zeros(len(c))
    nz = delta > 1e-9
    r, g, b = c[:, 0], c[:, 1], c[:, 2]
    i = nz & (mx == r)
    h[i] = ((g[i] - b[i]) / delta[i]) % 6.0
    i = nz & (mx == g) & ~(mx == r)
    h[i] = (b[i] - r[i]) / delta[i] + 2.0
    i = nz & (mx == b) & ~(mx == r) & ~(mx == g)
    h[i] = (r[i] - g[i]) / delta[i] + 4.0
    s = np.where(mx > 1e-9, delta / np.maximum(mx, 1e-9), 0.0)
    return np.stack([h / 6.0, s, mx], 1)


#: colour histogram layout: HUE_BINS hue bins at two saturation levels for coloured points
#: (saturation above GREY_SAT; the levels split at SAT_SPLIT: a hand's skin and a wooden handle
#: share a hue, not a saturation), then GREY_BINS brightness bins for grey ones (steel, black)
HUE_BINS, GREY_BINS, GREY_SAT, SAT_SPLIT = 16, 4, 0.25, 0.45
COLOR_DIM = 2 * HUE_BINS + GREY_BINS


def color_bins(rgb: np.ndarray) -> np.ndarray:
    """The colour-histogram bin (0 … COLOR_DIM − 1) of each colour: hue and saturation level for
    saturated colours (0 … 2·HUE_BINS − 1), brightness for greys (2·HUE_BINS …)."""
    hsv = rgb_to_hsv(rgb)
    hue = np.minimum((hsv[:, 0] * HUE_BINS + 0.5).astype(int) % HUE_BINS, HUE_BINS - 1)
    hue = hue + HUE_BINS * (hsv[:, 1] > SAT_SPLIT)
    grey = 2 * HUE_BINS + np.minimum((hsv[:, 2] * GREY_BINS).astype(int), GREY_BINS - 1)
    return np.where(hsv[:, 1] > GREY_SAT, hue, grey)


def color_histograms(keypoints: np.ndarray, xyz: np.ndarray, rgb: np.ndarray,
                     radius: float, max_points: int = 20000) -> np.ndarray:
    """Per keypoint, the normalised colour histogram (COLOR_DIM bins, summing to 1) of the points
    of (``xyz``, ``rgb``) within ``radius`` — the colour half of a SHOTCOLOR-like descriptor.
    A cloud of more than ``max_points`` is thinned evenly first (the histogram is a ratio)."""
    keypoints, xyz = np.asarray(keypoints, float), np.asarray(xyz, float)
    out = np.zeros((len(keypoints), COLOR_DIM))
    if len(keypoints) == 0 or len(xyz) == 0:
        return out
    step = max(1, len(xyz) // max_points)
    xyz, bins = xyz[::step], color_bins(np.asarray(rgb)[::step])
    nb = cKDTree(xyz).query_ball_point(keypoints, radius, return_sorted=False)
    lengths = np.fromiter((len(n) for n in nb), int, len(nb))
    if lengths.sum() == 0:
        return out
    flat = np.fromiter(itertools.chain.from_iterable(nb), int, int(lengths.sum()))
    rows = np.repeat(np.arange(len(nb)), lengths)
    out = np.bincount(rows * COLOR_DIM + bins[flat],
                      minlength=len(nb) * COLOR_DIM).reshape(len(nb), COLOR_DIM).astype(float)
    s = out.sum(1, keepdims=True)
    return np.divide(out, s, out=np.zeros_like(out), where=s > 0)


def color_fpfh(down: o3d.geometry.PointCloud, full_xyz: np.ndarray, full_rgb: np.ndarray | None,
               radius: float, color_weight: float = 1.0) -> o3d.pipelines.registration.Feature:
    """The keypoint descriptor: FPFH of ``down`` over ``radius`` (33 dims, each sub-histogram
    summing to 100) concatenated with a colour histogram over the same radius scaled to sum to
    ``100 · color_weight`` (so colour weighs like one FPFH sub-histogram when the weight is 1).
    Without colours (``full_rgb`` None or ``color_weight`` 0) it is plain FPFH.

    Why not SHOTCOLOR: Open3D has no SHOT family descriptor and PCL has no maintained Python
    binding; FPFH plus a support-region colour histogram is the same recipe as CSHOT.
    """
    shape = fpfh(down, radius)
    feats = [shape]
    if full_rgb is not None and color_weight > 0:
        hist = color_histograms(np.asarray(down.points), full_xyz, full_rgb, radius)
        feats.append(hist * (100.0 * color_weight))
    f = o3d.pipelines.registration.Feature()
    f.data = np.ascontiguousarray(np.hstack(feats).T)
    return f
