"""Frames and calibration (2.3.2, 6.1): homogeneous transforms, the Xtion↔Baxter chain, the SVD
rigid alignment of point sets and the least-squares homogeneous calibration of Eq. 2.1.

Convention. ``G_AB`` is the pose of frame B in frame A: it maps a point's B-coordinates to its
A-coordinates, ``[A_P; 1] = G_AB · [B_P; 1]``. Under this reading the dissertation's chain holds
as written: G_XB = G_XL · G_LB (Eq. 6.3) and G_XL = G_XA · G_LA⁻¹ (Eq. 6.4). Pure numpy/scipy;
no bus, no simulator.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def _check(G: np.ndarray, name: str = "G") -> np.ndarray:
    G = np.asarray(G, float)
    if G.shape != (4, 4):
        raise ValueError(f"{name} must be a 4×4 homogeneous transform, got shape {G.shape}")
    if not np.isfinite(G).all():
        raise ValueError(f"{name} has non-finite entries")
    if not np.allclose(G[3], [0, 0, 0, 1], atol=1e-9):
        raise ValueError(f"{name}'s last row must be [0 0 0 1], got {G[3].tolist()}")
    return G


def homogeneous(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """G = [[R, t], [0, 1]] (Eq. 6.1, 6.2) from a 3×3 rotation (or a scipy Rotation) and t."""
    R = R.as_matrix() if isinstance(R, Rotation) else np.asarray(R, float)
    if R.shape != (3, 3):
        raise ValueError(f"R must be 3×3, got {R.shape}")
    G = np.eye(4)
    G[:3, :3], G[:3, 3] = R, np.asarray(t, float).reshape(3)
    return G


def invert(G: np.ndarray) -> np.ndarray:
    """G⁻¹ of a rigid transform: [[Rᵀ, −Rᵀt], [0, 1]]."""
    G = _check(G)
    R, t = G[:3, :3], G[:3, 3]
    return homogeneous(R.T, -R.T @ t)


def apply(G: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Eq. 6.1: the (N, 3) ``points`` given in G's child frame, in its parent frame."""
    G = _check(G)
    P = np.asarray(points, float)
    if P.shape[-1] != 3:
        raise ValueError(f"points must be (..., 3), got {P.shape}")
    return P @ G[:3, :3].T + G[:3, 3]


def camera_to_marker_frame(G_XA: np.ndarray, G_LA: np.ndarray) -> np.ndarray:
    """Eq. 6.4: G_XL = G_XA · G_LA⁻¹ — the gripper camera L in the Xtion frame X, from one marker
    pattern A seen by both cameras."""
    return _check(G_XA, "G_XA") @ invert(_check(G_LA, "G_LA"))


def camera_to_base(G_XA: np.ndarray, G_LA: np.ndarray, G_LB: np.ndarray) -> np.ndarray:
    """Eq. 6.3 with 6.4: G_XB = G_XA · G_LA⁻¹ · G_LB — the Baxter base B in the Xtion frame,
    with G_LB (the base in the gripper camera's frame) from the robot's forward kinematics."""
    return camera_to_marker_frame(G_XA, G_LA) @ _check(G_LB, "G_LB")


def rigid_align(source: np.ndarray, target: np.ndarray,
                weights: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """The rigid G minimising Σ w‖G·source_i − target_i‖² (6.1.3, the SVD method of Arun et al.,
    ref. [120]): (G, RMS residual). Corresponding rows; at least 3 non-collinear points.

    The rotation is scipy's ``Rotation.align_vectors`` (the same SVD/Kabsch solution, with the
    reflection case handled) on the centred sets."""
    P, Q = np.asarray(source, float), np.asarray(target, float)
    if P.shape != Q.shape or P.ndim != 2 or P.shape[1] != 3:
        raise ValueError(f"source and target must be matching (N, 3) arrays, got {P.shape} and "
                         f"{Q.shape}")
    if len(P) < 3:
        raise ValueError(f"need at least 3 corresponding points, got {len(P)}")
    if not (np.isfinite(P).all() and np.isfinite(Q).all()):
        raise ValueError("points must be finite")
    w = np.ones(len(P)) if weights is None else np.asarray(weights, float)
    if w.shape != (len(P),) or (w < 0).any() or w.sum() <= 0:
        raise ValueError("weights must be N non-negative numbers, not all zero")
    cp, cq = (w @ P) / w.sum(), (w @ Q) / w.sum()
    if np.linalg.matrix_rank((P - cp) * np.sqrt(w)[:, None], tol=1e-9) < 2:
        raise ValueError("the source points are collinear: the rotation is not determined")
    R, _ = Rotation.align_vectors(Q - cq, P - cp, weights=w)
    G = homogeneous(R, cq - R.apply(cp))
    res = apply(G, P) - Q
    return G, float(np.sqrt((w * (res ** 2).sum(1)).sum() / w.sum()))


def homogeneous_calibration(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, float]:
    """Eq. 2.1: H = (AᵀA)⁻¹AᵀB — the least-squares homogeneous (affine: rotation, scale, shear and
    translation) map with [A_i 1]·H ≈ [B_i 1], from points A in one frame (motion capture) and
    the same points B in another (the robot's forward kinematics). Returns (H as a 4×4 acting on
    column vectors, i.e. Hᵀ of Eq. 2.1's row form; RMS residual). Solved by ``numpy.linalg.lstsq``
    (the same minimiser as the normal equations, without squaring the condition number)."""
    A, B = np.asarray(A, float), np.asarray(B, float)
    if A.shape != B.shape or A.ndim != 2 or A.shape[1] != 3:
        raise ValueError(f"A and B must be matching (N, 3) arrays, got {A.shape} and {B.shape}")
    if len(A) < 4:
        raise ValueError(f"need at least 4 corresponding points, got {len(A)}")
    Ah = np.hstack([A, np.ones((len(A), 1))])
    if np.linalg.matrix_rank(Ah) < 4:
        raise ValueError("the points A are coplanar: a 3D affine map is not determined")
    H_rows, *_ = np.linalg.lstsq(Ah, np.hstack([B, np.ones((len(B), 1))]), rcond=None)
    H = H_rows.T
    H[3] = [0, 0, 0, 1]
    res = apply_affine(H, A) - B
    return H, float(np.sqrt((res ** 2).sum(1).mean()))


def apply_affine(H: np.ndarray, points: np.ndarray) -> np.ndarray:
    """A 4×4 affine map (e.g. from :func:`homogeneous_calibration`) applied to (N, 3) points."""
    H = np.asarray(H, float)
    return np.asarray(points, float) @ H[:3, :3].T + H[:3, 3]
