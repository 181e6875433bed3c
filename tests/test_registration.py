"""Assembly-state estimation (5.3.1): registration, Eq. 5.9–5.11, symmetry, typed failures."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pad.core import pointcloud as pc
from pad.core import registration as R
from pad.sims import scans


def _T(rot: Rotation, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rot.as_matrix()
    T[:3, 3] = t
    return T


def _random_T(rng, max_t=0.1) -> np.ndarray:
    rot = Rotation.random(random_state=int(rng.integers(1 << 31)))
    return _T(rot, rng.uniform(-max_t, max_t, 3))


# --- Eq. 5.9 ------------------------------------------------------------------------------------

def test_eq_5_9_is_scipy_extrinsic_xyz_and_round_trips():
    rng = np.random.default_rng(0)
    for _ in range(50):
        psi, phi = rng.uniform(-np.pi, np.pi, 2)
        theta = rng.uniform(-np.pi / 2 + 0.01, np.pi / 2 - 0.01)
        rot = Rotation.from_euler("xyz", [psi, theta, phi])        # extrinsic x, then y, then z
        T = _T(rot, [0.043, -0.002, 0.020])
        s = R.state_from_transform(T)
        assert [s["psi"], s["theta"], s["phi"]] == pytest.approx([psi, theta, phi], abs=1e-9)
        assert (s["D_x"], s["D_y"], s["D_z"]) == pytest.approx((0.043, -0.002, 0.020))
        # the same as intrinsic Z-Y-X (yaw, pitch, roll) with the order reversed ...
        assert np.allclose(Rotation.from_euler("ZYX", [phi, theta, psi]).as_matrix(),
                           rot.as_matrix())
        assert np.allclose(R.transform_from_state(s), T)
    # ... and not intrinsic X-Y-Z
    rot = Rotation.from_euler("XYZ", [0.3, 0.4, 0.5])
    s = R.state_from_transform(_T(rot, [0, 0, 0]))
    assert [s["psi"], s["theta"], s["phi"]] != pytest.approx([0.3, 0.4, 0.5], abs=1e-3)


def test_state_validation():
    with pytest.raises(ValueError, match="4×4"):
        R.state_from_transform(np.eye(3))
    with pytest.raises(ValueError, match="missing phi"):
        R.transform_from_state({"D_x": 0, "D_y": 0, "D_z": 0, "psi": 0, "theta": 0})


# --- Eq. 5.10 / 5.11 ----------------------------------------------------------------------------

def test_eq_5_11_and_5_10_on_synthetic_transforms():
    rng = np.random.default_rng(1)
    P_r0, P_p0 = _random_T(rng), _random_T(rng)       # the models registered into CM_{i-1}
    S_prev = R.assembly_state(P_r0, P_p0)              # Eq. 5.11
    assert np.allclose(S_prev, np.linalg.inv(P_r0) @ P_p0)
    # action i moves both parts (in their own frames), and the assembly is rescanned elsewhere
    dr, dp, W = _random_T(rng, 0.02), _random_T(rng, 0.02), _random_T(rng)
    P_r1, P_p1 = W @ P_r0 @ dr, W @ P_p0 @ dp
    S_5_11 = R.assembly_state(P_r1, P_p1)
    # Eq. 5.10 with T_ri, T_pi the pose changes of each part in its own frame
    T_ri, T_pi = R.pose_change(W @ P_r0, P_r1), R.pose_change(W @ P_p0, P_p1)
    assert np.allclose(T_ri, dr) and np.allclose(T_pi, dp)
    S_5_10 = R.assembly_state(T_ri, T_pi, S_prev)
    assert np.allclose(S_5_10, S_5_11)
    assert np.allclose(S_5_10, np.linalg.inv(dr) @ S_prev @ dp)
    # S_0 = I (both models made in one frame): Eq. 5.10 reduces to Eq. 5.11
    assert np.allclose(R.assembly_state(P_r1, P_p1, np.eye(4)), S_5_11)
    with pytest.raises(ValueError, match="T_ref must be 4×4"):
        R.assembly_state(np.eye(3), np.eye(4))


def test_carry_forward_expresses_the_scan_in_the_reference_frame():
    rng = np.random.default_rng(2)
    pts = rng.uniform(-0.05, 0.05, (500, 3))
    T = _random_T(rng)
    back = R.carry_forward(pts @ T[:3, :3].T + T[:3, 3], T, voxel=None)
    assert np.allclose(back, pts)


# --- registration on scans ----------------------------------------------------------------------

@pytest.fixture(scope="module")
def scanned():
    cam = scans.scanner_camera()
    rng = np.random.default_rng(7)
    try:
        bolt = scans.scan_part("bolt", rng, cam).xyz
        board = scans.scan_part("red board", rng, cam).xyz
        asm = {"bolt": scans.pose([0.043, 0.0, 0.020])}
        a = scans.scan_assembly("red board", asm, rng, cam, points=3000)
        b = scans.scan_assembly("red board", asm, rng, cam, points=3000)
    finally:
        cam.close()
    inv = np.linalg.inv(a.T_frame_reference)
    model = a.xyz @ inv[:3, :3].T + inv[:3, 3]        # board + bolt, in the board's frame
    return dict(bolt=bolt, board=board, model=model, target=b)


def test_scans_are_about_3000_points_in_the_part_frame(scanned):
    for name in ("bolt", "board"):
        assert 2700 <= len(scanned[name]) <= 3300
    lo, hi = np.percentile(scanned["board"], [1, 99], axis=0)
    assert np.allclose((lo + hi)[:2] / 2, 0.0, atol=0.002)     # centred on the part's origin
    assert hi[2] == pytest.approx(0.020, abs=0.002)            # the board's top, 20 mm up


def _pieces_and_specks(rng, side: float) -> np.ndarray:
    """A fused 1 mm scan as the scanner makes one: a part's top (``side`` m square, 1 mm
    apart), a bolt floating 1 cm above it (216 points), a 40-point chip and a 25-point fleck
    off to the side, a thin rim 5.5–7.5 mm from the top's last points (linked to it or not,
    point by point), and lone specks of depth noise."""
    g = np.arange(0.0, side, 0.001)
    top = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    top = np.c_[top, np.full(len(top), 0.02)] + rng.normal(0, 2e-4, (len(top), 3))
    h = np.arange(0.0, 0.006, 0.001)
    bolt = np.stack(np.meshgrid(h, h, h), -1).reshape(-1, 3) + [0.01, 0.01, 0.03]
    chip = rng.normal([0.15, 0.0, 0.03], 0.001, (40, 3))
    fleck = rng.normal([0.0, 0.15, 0.03], 0.001, (25, 3))
    rim = np.c_[np.full(60, side + rng.uniform(0.0045, 0.0065, 60)),
                np.linspace(0, side, 60), np.full(60, 0.02)]
    specks = rng.uniform([-0.1, -0.1, 0.05], [0.2, 0.2, 0.1], (15, 3))
    return np.vstack([top, bolt, chip, fleck, rim, specks])


@pytest.mark.parametrize("side", [0.03, 0.08])
def test_dense_clustering_gives_dbscans_labels(side):
    rng = np.random.default_rng(0)
    for xyz in (_pieces_and_specks(rng, side), _pieces_and_specks(rng, side)[::3]):
        for eps, k in ((0.006, 6), (0.0025, 4)):
            got = pc.cluster_dense(xyz, eps, k)
            assert np.array_equal(got, pc.cluster(xyz, eps, k)), (len(xyz), eps, k)
            assert got.max() >= 3        # pieces, and specks as noise: not a trivial case
            assert (got < 0).any()
    # a border point within eps of two clusters goes to the one DBSCAN creates first (the one
    # holding the first point): here the shorter line, listed first, and not the nearer one
    x = np.r_[np.arange(0.0, 0.0505, 0.001), np.arange(0.061, 0.2, 0.001), 0.0559]
    xyz = np.c_[x, np.full(len(x), 0.3), np.zeros(len(x))]
    got = pc.cluster_dense(xyz, 0.006, 6)
    assert np.array_equal(got, pc.cluster(xyz, 0.006, 6))
    assert got[-1] == got[0] == 1 and got[-2] == 0
    # … the cluster of the first point, though the other's points come before its own near it
    order = np.r_[0, np.arange(51, len(x) - 1), np.arange(1, 51), len(x) - 1]
    got = pc.cluster_dense(xyz[order], 0.006, 6)
    assert np.array_equal(got, pc.cluster(xyz[order], 0.006, 6)) and got[-1] == got[0]
    # neighbours are those closer than eps, as Open3D's: on a line 1/8 apart (exact in binary)
    # a point has 7 within 0.5 counting itself, 9 with those at exactly 0.5
    line = np.c_[np.arange(40) * 0.125, np.zeros((40, 2))]
    for k, want in ((8, -1), (7, 0)):
        assert np.all(pc.cluster(line, 0.5, k) == want)
        assert np.all(pc.cluster_dense(line, 0.5, k) == want)
    assert len(pc.cluster_dense(np.zeros((0, 3)), 0.006, 6)) == 0
    assert np.all(pc.cluster_dense(np.eye(3), 0.006, 6) == -1)


def test_a_scans_speck_filter_is_open3ds_dbscan(monkeypatch):
    """A fused scan of a bolted board: the dense clustering labels it as Open3D's DBSCAN."""
    seen = []
    real = pc.cluster_dense

    def spy(xyz, eps, min_points):
        got = real(xyz, eps, min_points)
        seen.append(np.array_equal(pc.cluster(xyz, eps, min_points), got))
        return got

    monkeypatch.setattr(pc, "cluster_dense", spy)
    cam = scans.scanner_camera()
    try:
        scans.scan_assembly("red board", {"bolt": scans.pose([0.043, 0.0, 0.054])},
                            np.random.default_rng(3), cam)
    finally:
        cam.close()
    assert seen == [True]


def test_register_recovers_a_rescan_at_a_random_pose(scanned):
    """The assembly (asymmetric) scanned twice; the second scan's random placement is found
    to < 2 mm and < 1°, at ~3,000 points, in well under a second."""
    truth = scanned["target"].T_frame_reference
    r = R.register(scanned["model"], scanned["target"].xyz, seed=0)
    assert r.ok, r
    assert np.linalg.norm(r.T[:3, 3] - truth[:3, 3]) < 0.002
    assert R.rotation_error_deg(r.T, truth) < 1.0
    assert r.fitness > 0.8 and r.rmse < 0.002
    assert r.time_s < 1.5


def test_same_seed_gives_the_identical_transform(scanned):
    a = R.register(scanned["model"], scanned["target"].xyz, seed=3)
    b = R.register(scanned["model"], scanned["target"].xyz, seed=3)
    assert np.array_equal(a.T, b.T) and a.fitness == b.fitness


def test_icp_alone_fails_on_a_flipped_bolt_where_ransac_plus_icp_does_not(scanned):
    """Fig. 5.9: the bolt turned upside down about its centre."""
    bolt = scanned["bolt"]
    c = bolt.mean(0)
    Rx = Rotation.from_euler("x", 180, degrees=True).as_matrix()
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = Rx, c - Rx @ c
    target = bolt @ Rx.T + T[:3, 3]
    both = R.register(bolt, target, method="both", seed=0)
    icp = R.register(bolt, target, method="icp", min_fitness=0.0)
    assert both.ok and R.axis_error_deg(both.T, T, [0, 0, 1]) < 2.0
    assert R.axis_error_deg(icp.T, T, [0, 0, 1]) > 20.0


def test_symmetry_of_the_models(scanned):
    bolt = R.rotational_symmetry(scanned["bolt"])
    assert bolt.continuous and abs(bolt.axis[2]) > 0.99
    board = R.rotational_symmetry(scanned["board"])
    assert board.order == 2 and abs(board.axis[2]) > 0.99
    assert R.ambiguous_angle(np.eye(4), bolt.axis) == "phi"
    assert not R.rotational_symmetry(scanned["model"]).any     # the bolt breaks the board's


def test_estimate_state_of_an_inserted_bolt(scanned):
    """Step 1 of Table 5.4 on synthetic scans: S within 2 mm of the truth — not of its 180° twin:
    the board's off-centre holes decide the branch — and the square bolt's turn observed."""
    cam = scans.scanner_camera()
    try:
        truth = scans.pose([0.043, 0.0, 0.054])
        cm = scans.scan_assembly("red board", {"bolt": truth}, np.random.default_rng(11), cam)
    finally:
        cam.close()
    st = R.estimate_state(scanned["board"], scanned["bolt"], cm.xyz, seed=0)
    assert st.ok, st
    assert np.linalg.norm(st.S[:3, 3] - truth[:3, 3]) < 0.002
    assert R.rotation_error_deg(st.S, truth) < 3.0      # the whole rotation, its turn too
    assert st.case == 2 and not st.symmetry_ambiguous and st.ambiguous_angle is None
    assert st.reference_symmetry == 0   # nearly 2-fold, but the data decided the branch
    board_twin = R.decide_reference_branch(
        scanned["board"], cm.xyz, st.T_ref @ R.rotational_symmetry(scanned["board"]).rotation(np.pi),
        R.rotational_symmetry(scanned["board"]), R.part_voxel(scanned["board"]))
    assert R.rotation_error_deg(board_twin[0], st.T_ref) < 1.0   # from the twin back to it
    assert set(st.state) == {"D_x", "D_y", "D_z", "psi", "theta", "phi"}


def test_the_square_bolts_wrench_turn_is_observed_and_a_round_screws_turn_is_not(scanned):
    """Eq. 5.15: the bolt wrenched 30° gives φ ≈ 30° (the dissertation: 31.47°), although its
    model is round at the registration's voxel (a square head on a round shaft); the screw, a
    solid of revolution, has its turn reported ambiguous (φ) and resolved toward the prior."""
    cam = scans.scanner_camera()
    rng = np.random.default_rng(12)
    try:
        screw = scans.scan_part("screw", rng, cam).xyz
        bolt_T = scans.pose([0.043, 0.0, 0.054], np.deg2rad(30))
        screw_T = scans.pose([-0.03, 0.0, 0.02], np.deg2rad(50))
        wrenched = scans.scan_assembly("red board", {"bolt": bolt_T}, rng, cam)
        screwed = scans.scan_assembly("red board", {"screw": screw_T}, rng, cam)
    finally:
        cam.close()
    assert R.rotational_symmetry(scanned["bolt"]).continuous    # round at the voxel
    st = R.estimate_state(scanned["board"], scanned["bolt"], wrenched.xyz, seed=0)
    assert st.ok and not st.symmetry_ambiguous
    assert np.degrees(st.state["phi"]) == pytest.approx(30.0, abs=3.0)
    assert R.rotation_error_deg(st.S, bolt_T) < 3.0
    st = R.estimate_state(scanned["board"], screw, screwed.xyz, seed=0)
    assert st.ok and st.symmetry_ambiguous and st.ambiguous_angle == "phi"
    assert abs(np.degrees(st.state["phi"])) < 1.0               # the prior's turn, not 50°
    assert R.axis_error_deg(st.S, screw_T, [0, 0, 1]) < 2.0


def test_icp_from_many_starts_on_threads_equals_icp_from_each(scanned):
    """The registration's ICP starts run on two threads (``_icp_starts``); each start's result
    is :func:`pc.icp`'s from that start, in order."""
    from scipy.spatial import cKDTree
    from pad.core import pointcloud as pc
    v = R.part_voxel(scanned["bolt"])
    src = np.asarray(pc.downsample(pc.to_o3d(scanned["bolt"]), v).points)
    tgt = R._prepare(scanned["bolt"], v / 2, "target")
    pts, nrm = np.asarray(tgt.points), np.asarray(tgt.normals)
    rng = np.random.default_rng(2)
    starts = [np.eye(4)] + [scans.pose(rng.normal(0, 0.003, 3), rng.normal(0, 0.2))
                            for _ in range(4)]
    tree = cKDTree(pts)
    many = R._icp_starts(src, pts, starts, 2 * v, target_normals=nrm, tree=tree, iterations=15)
    for T0, (T, fit, rmse) in zip(starts, many):
        T1, fit1, rmse1 = pc.icp(src, pts, T0, 2 * v, target_normals=nrm, tree=tree,
                                 iterations=15)
        assert np.abs(T - T1).max() < 1e-9 and fit == fit1 and rmse == pytest.approx(rmse1)


def test_prepared_clouds_are_keyed_by_content(scanned):
    """The memo of downsampled clouds gives a copy of the same points the same cloud, and a
    cloud differing in one coordinate its own."""
    bolt = scanned["bolt"]
    a = R._prepare(bolt, 0.003, "source")
    assert R._prepare(bolt.copy(), 0.003, "source") is a
    moved = bolt.copy()
    moved[0, 0] += 0.01
    b = R._prepare(moved, 0.003, "source")
    assert b is not a and not np.array_equal(np.asarray(a.points), np.asarray(b.points))
    assert R._prepare(bolt, 0.003, "source", normals=False).has_normals() is False
    assert a.has_normals()


# --- typed failures -----------------------------------------------------------------------------

def test_failures_are_typed_with_a_reason(scanned):
    board = scanned["board"]
    empty = R.register(np.zeros((0, 3)), board)
    assert not empty.ok and isinstance(empty, R.RegistrationFailure)
    assert "source cloud is empty" in empty.reason and empty.T is None
    tiny = R.register(board[:10], board)
    assert not tiny.ok and "10 points" in tiny.reason and f"minimum {R.MIN_POINTS}" in tiny.reason
    # a flat patch far away: registration "succeeds" numerically but the clouds do not overlap
    rng = np.random.default_rng(5)
    patch = np.c_[rng.uniform(0, 0.3, (3000, 2)), rng.normal(0, 0.0005, 3000)] + [1.0, 1.0, 0]
    far = R.register(scanned["bolt"], patch, seed=0)
    assert not far.ok and "do not overlap" in far.reason and far.fitness < R.MIN_FITNESS
    st = R.estimate_state(board, scanned["bolt"], np.zeros((0, 3)))
    assert not st.ok and st.stage == "reference" and "empty" in st.reason
    st = R.estimate_state(board, scanned["bolt"][:5], scanned["target"].xyz)
    assert not st.ok and st.stage == "part" and "minimum" in st.reason


def test_bad_arguments_raise():
    pts = np.zeros((50, 3))
    with pytest.raises(ValueError, match="shape"):
        R.register(np.zeros((50, 2)), pts)
    with pytest.raises(ValueError, match="method 'sac'"):
        R.register(pts, pts, method="sac")
    with pytest.raises(ValueError, match="hypotheses"):
        R.register(pts, pts, hypotheses=0)


def test_registration_benchmark_compares_like_with_like():
    """``pad bench registration``: each figure against its baseline (one thread; Open3D's
    DBSCAN) gives the identical result (the timings themselves are the benchmark's, not
    asserted)."""
    from pad.bench.registration import measure
    res = measure(seed=0, repeats=1)
    assert set(res["figures"]) == {"state estimate, nut's step [s]", "ICP from 8 starts [s]",
                                   "RANSAC, 2 seeds [s]", "scanner's speck filter, fused scan [s]"}
    assert all(f["same_result"] and f["ours_s"] > 0 and f["baseline_s"] > 0
               for f in res["figures"].values())


def _square_headed_bolt(rng, n=3000, square=True):
    """Points on a 10 mm round shaft (52 mm) under an 18 mm head (8 mm), square or round."""
    k = n // 2
    a, z = rng.uniform(0, 2 * np.pi, k), rng.uniform(0, 0.052, k)
    shaft = np.c_[0.005 * np.cos(a), 0.005 * np.sin(a), z]
    m = (n - k) // 5
    if not square:
        b = rng.uniform(0, 2 * np.pi, 5 * m)
        return np.vstack([shaft, np.c_[0.009 * np.cos(b), 0.009 * np.sin(b),
                                       rng.uniform(0.052, 0.06, 5 * m)]])
    u, v = rng.uniform(-0.009, 0.009, (5, m)), rng.uniform(0.052, 0.06, (5, m))
    side = np.full(m, 0.009)
    faces = [np.c_[u[0], rng.uniform(-0.009, 0.009, m), np.full(m, 0.06)],   # top
             np.c_[side, u[1], v[1]], np.c_[-side, u[2], v[2]],               # ±x sides
             np.c_[u[3], side, v[3]], np.c_[u[4], -side, v[4]]]               # ±y sides
    return np.vstack([shaft, *faces])


@pytest.mark.parametrize("turn", [0.0, 20.0, -35.0])
def test_observe_turn_reads_a_square_heads_turn_on_arrays(turn):
    """The core on synthetic arrays: a scene of the bolt turned by ``turn`` about its axis (other
    samples, 0.3 mm noise) gives that turn back to half a degree, nearest the pose as given of
    the square's four; the same with a round head gives None (nothing to read)."""
    rng = np.random.default_rng(5)
    sym = R.Symmetry(-1, np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 0.03]))
    for square in (True, False):
        model = _square_headed_bolt(rng, square=square)
        G = sym.rotation(np.deg2rad(turn))
        scene = pc.transform(G, _square_headed_bolt(rng, square=square))
        scene = scene + rng.normal(0, 0.0003, scene.shape)
        T, got = R.observe_turn(model, scene, np.eye(4), sym, 0.0032)
        if not square:
            assert got is None and np.array_equal(T, np.eye(4))
            continue
        assert got == pytest.approx(turn, abs=0.5)
        assert R.rotation_error_deg(T, G) < 0.5
