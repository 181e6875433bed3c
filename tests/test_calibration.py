"""core.calibration: frames (6.1), the Xtion↔Baxter chain (Eq. 6.3, 6.4), SVD alignment (6.1.3)
and the least-squares calibration of Eq. 2.1 — on arrays."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pad.core import calibration as C


def _rand_G(rng):
    return C.homogeneous(Rotation.random(random_state=rng), rng.uniform(-1, 1, 3))


def test_homogeneous_invert_apply():
    rng = np.random.default_rng(0)
    G = _rand_G(rng)
    P = rng.normal(size=(5, 3))
    assert np.allclose(C.apply(C.invert(G), C.apply(G, P)), P)
    assert np.allclose(C.invert(G) @ G, np.eye(4))
    with pytest.raises(ValueError, match="4×4"):
        C.invert(np.eye(3))
    with pytest.raises(ValueError, match="last row"):
        C.invert(np.ones((4, 4)))


def test_xtion_to_baxter_chain_recovers_the_base():
    """A marker pattern A seen by the Xtion X and the gripper camera L: G_XB = G_XA·G_LA⁻¹·G_LB."""
    rng = np.random.default_rng(1)
    G_XB, G_LB, G_XA = _rand_G(rng), _rand_G(rng), _rand_G(rng)
    G_XL = G_XB @ C.invert(G_LB)
    G_LA = C.invert(G_XL) @ G_XA          # what the gripper camera would measure
    assert np.allclose(C.camera_to_marker_frame(G_XA, G_LA), G_XL)
    assert np.allclose(C.camera_to_base(G_XA, G_LA, G_LB), G_XB)


def test_rigid_alignment_exact_noisy_and_degenerate():
    rng = np.random.default_rng(2)
    G = _rand_G(rng)
    P = rng.uniform(-0.2, 0.2, (20, 3))
    G_est, rms = C.rigid_align(P, C.apply(G, P))
    assert np.allclose(G_est, G, atol=1e-9) and rms < 1e-9
    noisy = C.apply(G, P) + rng.normal(0, 0.001, P.shape)
    G_n, rms_n = C.rigid_align(P, noisy)
    assert 0.0005 < rms_n < 0.002
    assert np.linalg.norm(G_n[:3, 3] - G[:3, 3]) < 0.002
    assert np.isclose(np.linalg.det(G_n[:3, :3]), 1.0)   # a rotation, never a reflection
    mirrored = P * [1, 1, -1]
    assert np.isclose(np.linalg.det(C.rigid_align(P, mirrored)[0][:3, :3]), 1.0)
    with pytest.raises(ValueError, match="collinear"):
        C.rigid_align(np.outer(np.arange(5.0), [1, 2, 3]), np.outer(np.arange(5.0), [1, 2, 3]))
    with pytest.raises(ValueError, match="at least 3"):
        C.rigid_align(P[:2], P[:2])


def test_least_squares_homogeneous_calibration_eq_2_1():
    """The robot waves its arm: mocap positions A and forward-kinematics positions B."""
    rng = np.random.default_rng(3)
    H_true = _rand_G(rng)
    H_true[:3, :3] *= 1.05                               # a scale, which Eq. 2.1 allows
    A = rng.uniform(-0.3, 0.3, (200, 3))
    B = C.apply_affine(H_true, A)
    H, rms = C.homogeneous_calibration(A, B)
    assert np.allclose(H, H_true, atol=1e-9) and rms < 1e-9
    H_n, rms_n = C.homogeneous_calibration(A, B + rng.normal(0, 0.002, B.shape))
    assert rms_n < 0.004 and np.abs(H_n - H_true).max() < 0.01
    with pytest.raises(ValueError, match="coplanar"):
        C.homogeneous_calibration(A * [1, 1, 0], B)
