"""3D object recognition (4.3.1, 5.4.1) and its calibration into P(O | ψ_o) (Eq. 3.4, 4.9)."""
import numpy as np
import open3d as o3d
import pytest
from scipy.spatial import cKDTree

from pad.core import objects as OB
from pad.core import pointcloud as pc
from pad.evals import objects as EO
from pad.sims import rgbd, scans

NAMES = ("red board", "bolt", "hammer", "screwdriver", "wrench", "saw", "cereal box")


@pytest.fixture(scope="module")
def world():
    cam = rgbd.RGBDCamera(EO.WIDTH, EO.HEIGHT)
    lib = EO.build_library(cam, NAMES, np.random.default_rng(0))
    yield cam, lib
    cam.close()


def _near(det: OB.Detection, pos, tol=0.01) -> bool:
    return np.linalg.norm(det.position[:2] - np.asarray(pos)[:2]) < tol


def _box(size, per_side: int) -> tuple[np.ndarray, np.ndarray]:
    """A box of ``size`` standing on z = 0 (its base's centre at the origin): a grid of
    ``per_side`` × ``per_side`` points on each of its six faces, and their outward normals."""
    g = np.linspace(-0.5, 0.5, per_side)
    faces = []
    for axis in range(3):
        for sign in (-1, 1):
            u, v = np.meshgrid(g, g)
            p = np.zeros((u.size, 3))
            p[:, axis] = 0.5 * sign
            p[:, [a for a in range(3) if a != axis]] = np.stack([u.ravel(), v.ravel()], 1)
            n = np.zeros_like(p)
            n[:, axis] = sign
            faces.append((p, n))
    size = np.asarray(size, float)
    xyz = np.concatenate([p for p, _ in faces]) * size + [0, 0, size[2] / 2]
    return xyz, np.concatenate([n for _, n in faces])


def _array_template(name: str, xyz: np.ndarray, normals: np.ndarray, voxel: float
                    ) -> OB.Template:
    """A template made from arrays, its keypoints (``down``) the points themselves."""
    down = pc.to_o3d(xyz, np.zeros((len(xyz), 3), np.uint8))
    down.normals = o3d.utility.Vector3dVector(normals)
    return OB.Template(name, xyz, np.zeros((len(xyz), 3), np.uint8), normals, voxel, 4,
                       np.ones(pc.COLOR_DIM) / pc.COLOR_DIM, False, down)


def test_templates_follow_the_view_protocol(world):
    _, lib = world
    assert lib.names == list(NAMES)
    assert lib.template("bolt").views == 2 and lib.template("bolt").symmetric
    assert lib.template("red board").views == 4 and not lib.template("red board").symmetric
    board = lib.template("red board")
    assert board.size[:2] == pytest.approx([0.12, 0.08], abs=0.01)   # in the object's frame
    top = board.xyz[board.xyz[:, 2] > 0.015, 2]
    assert np.median(top) == pytest.approx(0.02, abs=0.0015)                # its top face
    with pytest.raises(ValueError, match="no template for 'drill'"):
        lib.template("drill")
    # how low an object can look with its tall part hidden: a hammer's handle, a board's top
    hammer = lib.template("hammer")
    assert hammer.low_top == pytest.approx(0.027, abs=0.005) and hammer.size[2] > 0.08
    assert board.low_top == pytest.approx(0.02, abs=0.003)


def test_recognizes_the_object_in_a_clean_scene(world):
    cam, lib = world
    T_wc = rgbd.scene_camera()
    pos, yaw = [0.52, 0.06, rgbd.TABLE_HEIGHT], 0.7
    cam.place("red board", pos, [0, 0, np.sin(yaw / 2), np.cos(yaw / 2)])
    try:
        xyz, rgb = cam.capture(T_wc, np.random.default_rng(1))
    finally:
        cam.hide("red board")
    dets = OB.recognize(xyz, rgb, T_wc, lib, seed=0)
    assert [d.name for d in dets] == ["red board"]
    d = dets[0]
    assert _near(d, pos, 0.005) and d.visible > 0.9 and d.fitness > 0.8
    # the board looks the same turned by 180°: compare the yaw modulo π
    est = np.arctan2(d.T_world_object[1, 0], d.T_world_object[0, 0])
    assert abs((est - yaw + np.pi / 2) % np.pi - np.pi / 2) < np.radians(3)
    assert abs(d.T_world_object[2, 3] - rgbd.TABLE_HEIGHT) < 0.005


@pytest.mark.parametrize("name, pos, yaw", [
    # an 18 mm-thin wrench turned between the upright starts' 45° yaw steps: ICP from the
    # nearest step slid it 3 cm along itself; a start along the cluster's long axis finds it
    ("wrench", [0.5215, 0.2328, rgbd.TABLE_HEIGHT], 1.4774),
    # a saw with its handle's end towards the camera: a face the turntable saw only at a grazing
    # angle, whose scene points were taken for a bigger look-alike beyond the template; and
    # seen along its axis, ICP left it 5 cm off that way
    ("saw", [0.4302, -0.0599, rgbd.TABLE_HEIGHT], -2.967),
    # a tall box: its upright starts were put over the centroid of its seen near side, 3 cm
    # off its middle, and at the right turn scored worse than at wrong ones
    ("cereal box", [0.498, 0.016, rgbd.TABLE_HEIGHT], np.radians(-96.9))])
def test_recognizes_long_objects_whatever_their_turn(world, name, pos, yaw):
    cam, lib = world
    T_wc = rgbd.scene_camera()
    hits = 0
    for k in range(3):
        cam.place(name, pos, [0, 0, np.sin(yaw / 2), np.cos(yaw / 2)])
        try:
            xyz, rgb = cam.capture(T_wc, np.random.default_rng([5, k]))
        finally:
            cam.hide(name)
        dets = OB.recognize(xyz, rgb, T_wc, lib, seed=k)
        hits += [d.name for d in dets] == [name] and _near(dets[0], pos, 0.02)
    assert hits == 3


def test_upright_starts_put_the_seen_side_over_the_cluster():
    """:func:`_seen_over`: a box seen from one side is placed so that its sensor-facing points'
    centroid lies over the cluster's, in the table's plane (not its middle over that
    centroid)."""
    xyz, normals = _box([0.2, 0.1, 0.3], 11)
    t = _array_template("box", xyz, normals, 0.01)
    z = np.array([0.0, -np.sqrt(0.5), -np.sqrt(0.5)])      # table normal in the camera frame
    T_true = np.eye(4)
    T_true[:3, :3] = np.stack([[1.0, 0, 0], np.cross(z, [1.0, 0, 0]), z], 1)
    T_true[:3, 3] = [0.02, 0.3, 0.9]
    p = xyz @ T_true[:3, :3].T + T_true[:3, 3]
    seen = np.einsum("ij,ij->i", normals @ T_true[:3, :3].T, p) < 0
    c = p[seen].mean(0)
    wrong = T_true.copy()
    wrong[:3, 3] = c - (c - T_true[:3, 3]) @ z * z    # the middle over the seen centroid
    T = OB._seen_over(t, wrong, c, z)
    assert np.linalg.norm(T[:3, 3] - T_true[:3, 3]) < 0.01 < np.linalg.norm(wrong[:3, 3] - T_true[:3, 3])


def test_recognizes_the_board_among_look_alikes_and_clutter(world):
    """Fig. 5.7 (c, d): red blocks of other sizes are not taken for the red board."""
    cam, lib = world
    for k in range(2):
        scene = EO.make_scene(cam, "red board", "clutter", np.random.default_rng([3, k]),
                               NAMES[:4])
        dets = OB.recognize(scene.xyz, scene.rgb, scene.T_world_camera, lib, seed=0)
        decision, _ = EO._decide(scene, dets)
        assert decision == "red board"
        boards = [d for d in dets if d.name == "red board"]
        target = scene.objects[0]
        assert len(boards) == 1 and _near(boards[0], target.T[:3, 3], 0.01)
        for look in (p for p in scene.objects if p.role == "lookalike"):
            assert not any(_near(d, look.T[:3, 3], 0.04) for d in boards)


def test_recognizes_a_partly_hidden_object(world):
    cam, lib = world
    scene = EO.make_scene(cam, "hammer", "occlusion", np.random.default_rng([4, 0]), NAMES[:4])
    assert 0.05 < scene.occluded < 0.5
    dets = OB.recognize(scene.xyz, scene.rgb, scene.T_world_camera, lib, seed=0)
    assert EO._decide(scene, dets)[0] == "hammer"


def test_a_small_part_under_the_edge_of_a_board_of_another_colour_is_found(world):
    """A red board laid across a grey nut (a fresh occlusion scene, `pad eval objects --seed 1`'s
    first nut scene, built again): the nut's seen points lie within 3 of the board's voxels, so a
    claim of everything near the board took them all, and a nut found beside the board was
    suppressed as a piece of it. A colour outside an object's colour mask, beside it, is another
    object."""
    cam, _ = world
    lib = EO.build_library(cam, ("red board", "nut"), np.random.default_rng([1, 0]))
    nut, board = [0.6181, -0.0324, rgbd.TABLE_HEIGHT], [0.6095, -0.0827, 0.911]
    cam.add_object("nut")
    cam.add_object("red board", "occluder")
    cam.place("nut", nut, EO._quat_z(-0.4854))
    cam.place("occluder", board, EO._quat_z(0.1773))
    T_wc = rgbd.scene_camera()
    try:
        xyz, rgb = cam.capture(T_wc, np.random.default_rng(2))
    finally:
        cam.hide("nut")
        cam.hide("occluder")
    # (seed 1's search misses the board itself, lying on the nut off the table: a weakness of
    # its own, not this test's)
    dets = OB.recognize(xyz, rgb, T_wc, lib, seed=0)
    assert sorted(d.name for d in dets) == ["nut", "red board"]
    assert _near(next(d for d in dets if d.name == "nut"), nut, 0.01)
    assert _near(next(d for d in dets if d.name == "red board"), board, 0.01)


def test_recognition_is_deterministic_and_can_come_up_empty(world):
    cam, lib = world
    T_wc = rgbd.scene_camera()
    cam.place("bolt", [0.45, -0.1, rgbd.TABLE_HEIGHT])
    try:
        xyz, rgb = cam.capture(T_wc, np.random.default_rng(2))
    finally:
        cam.hide("bolt")
    a = OB.recognize(xyz, rgb, T_wc, lib, seed=5)
    b = OB.recognize(xyz, rgb, T_wc, lib, seed=5)
    assert [d.name for d in a] == [d.name for d in b] == ["bolt"]
    assert all(np.array_equal(x.T_world_object, y.T_world_object) for x, y in zip(a, b))
    empty_xyz, empty_rgb = cam.capture(T_wc, np.random.default_rng(3))   # the bare table
    assert OB.recognize(empty_xyz, empty_rgb, T_wc, lib) == []
    # an object the library does not know is not forced into a known class
    cam.add_object("drill")
    cam.place("drill", [0.5, 0.0, rgbd.TABLE_HEIGHT])
    try:
        xyz, rgb = cam.capture(T_wc, np.random.default_rng(4))
    finally:
        cam.hide("drill")
    assert OB.recognize(xyz, rgb, T_wc, lib) == []


def test_recognize_validates_its_input(world):
    _, lib = world
    with pytest.raises(ValueError, match="does not match"):
        OB.recognize(np.zeros((10, 3)), np.zeros((9, 3), np.uint8), np.eye(4), lib)
    with pytest.raises(ValueError, match="4×4"):
        OB.recognize(np.zeros((10, 3)), np.zeros((10, 3), np.uint8), np.eye(3), lib)
    with pytest.raises(ValueError, match="library is empty"):
        OB.recognize(np.zeros((10, 3)), np.zeros((10, 3), np.uint8), np.eye(4),
                     OB.TemplateLibrary())


def test_template_view_with_nothing_on_the_turntable_is_refused():
    cam = rgbd.RGBDCamera(160, 120)
    try:
        T = rgbd.lazy_susan_camera()
        xyz, rgb = cam.capture(T, np.random.default_rng(0))
    finally:
        cam.close()
    with pytest.raises(ValueError, match="above the turntable"):
        OB.TemplateLibrary().add_view("bolt", xyz, rgb, T, scans.turntable_pose(0.0))


# --- P(O | ψ_o) ---------------------------------------------------------------------------------

def test_calibrate_gives_row_stochastic_posteriors():
    classes = ("milk box", "cup", "bowl")
    conf = np.array([[19, 1, 0, 0], [1, 48, 0, 1], [0, 0, 20, 0]])   # with "not detected"
    post = OB.calibrate(conf, classes)
    assert post.decisions == classes + (OB.NOT_DETECTED,)
    assert post.P.shape == (4, 3)
    assert np.allclose(post.P.sum(1), 1.0)
    # Bayes with Laplace smoothing: P(O = milk box | ψ = milk box) = (19 + 1) / (20 + 3)
    assert post.posterior("milk box")[0] == pytest.approx(20 / 23)
    assert post.posterior(None) == pytest.approx(post.posterior(OB.NOT_DETECTED))
    assert np.argmax(post.posterior("cup")) == 1
    square = OB.calibrate(conf[:, :3], classes, alpha=0.0)
    assert square.decisions == classes and np.allclose(square.P.sum(1), 1.0)
    assert square.posterior("bowl") == pytest.approx([0, 0, 1])
    with pytest.raises(ValueError, match="decision 'spoon'"):
        post.posterior("spoon")
    with pytest.raises(ValueError, match="one row per class"):
        OB.calibrate(conf[:2], classes)
    with pytest.raises(ValueError, match="columns"):
        OB.calibrate(np.ones((3, 6)), classes)


def test_manipulated_object_is_the_one_nearest_the_hand():
    def det(name, c):
        return OB.Detection(name, np.eye(4), 1.0, 1.0, 0.001, np.asarray(c, float), 100, 1.0,
                            1.0, 0)

    dets = [det("bolt", [0.5, 0.1, 0.92]), det("hammer", [0.4, -0.2, 0.92])]
    assert OB.manipulated_object(dets, [0.42, -0.18, 1.0]).name == "hammer"
    assert OB.manipulated_object(dets, [0.5, 0.1, 1.0], max_distance=0.1).name == "bolt"
    assert OB.manipulated_object(dets, [0.0, 0.0, 1.5], max_distance=0.2) is None
    assert OB.manipulated_object([], [0, 0, 0]) is None


def test_colour_descriptor_separates_hand_and_handle_saturation():
    skin, wood = np.array([[230, 190, 160]], np.uint8), np.array([[150, 100, 55]], np.uint8)
    assert pc.color_bins(skin)[0] != pc.color_bins(wood)[0]
    hist = pc.color_histograms(np.zeros((1, 3)), np.zeros((5, 3)), np.repeat(wood, 5, 0), 0.01)
    assert hist.sum() == pytest.approx(1.0) and hist.shape == (1, pc.COLOR_DIM)


def test_scene_memory_confirms_resting_objects_and_skips_unchanged_empty_clusters(world):
    """recognize_with_memory: a second scan of an unchanged scene gives what a full search
    gives; the unknown object's cluster, empty in the first scan, is not searched again; an
    object taken away is not kept by the memory; a remembered class the scene contradicts is
    not forced on what is there."""
    cam, lib = world
    T_wc = rgbd.scene_camera()
    cam.add_object("drill")      # not in the library: its cluster holds no template
    cam.place("red board", [0.50, 0.08, rgbd.TABLE_HEIGHT], [0, 0, np.sin(0.2), np.cos(0.2)])
    cam.place("hammer", [0.45, -0.15, rgbd.TABLE_HEIGHT])
    cam.place("drill", [0.62, -0.05, rgbd.TABLE_HEIGHT])
    try:
        scans_ = [cam.capture(T_wc, np.random.default_rng(10 + k)) for k in range(2)]
        cam.hide("hammer")
        taken = cam.capture(T_wc, np.random.default_rng(12))
    finally:
        for n in ("red board", "hammer", "drill"):
            cam.hide(n)
    first, memory = OB.recognize_with_memory(*scans_[0], T_wc, lib, OB.SceneMemory(), seed=0)
    assert sorted(d.name for d in first) == ["hammer", "red board"]
    assert sorted(n for n, _ in memory.resting) == ["hammer", "red board"]
    assert len(memory.empty) >= 1                       # the drill
    full = OB.recognize(*scans_[1], T_wc, lib, seed=0)
    second, memory2 = OB.recognize_with_memory(*scans_[1], T_wc, lib, memory, seed=0)
    assert sorted(d.name for d in second) == sorted(d.name for d in full)
    for d in second:
        e = next(e for e in full if e.name == d.name)
        assert np.linalg.norm(d.position - e.position) < 0.005
    # the drill's point set was recognised as the one searched before: carried, not searched
    assert any(any(E is F for F in memory.empty) for E in memory2.empty)
    after, _ = OB.recognize_with_memory(*taken, T_wc, lib, memory2, seed=0)
    assert [d.name for d in after] == ["red board"]
    board = next(T for n, T in memory.resting if n == "red board")
    wrong = OB.SceneMemory((("hammer", board),), ())
    dets = OB.recognize_with_memory(*scans_[1], T_wc, lib, wrong, seed=0)[0]
    assert sorted(d.name for d in dets) == ["hammer", "red board"]   # the hammer is its own
    assert not any(d.name == "hammer" and np.linalg.norm(d.position - board[:3, 3]) < 0.05
                   for d in dets)


def test_a_recognition_asked_to_stop_ends_within_the_scene_and_asking_changes_nothing(world):
    """``should_stop`` is asked between the remembered objects' confirmations and before each
    template's hypotheses: a scene is several of them, so a stop is heard inside one. When it
    says True the scene has no result (RecognitionStopped); when it never does, the detections
    are exactly those of a run without it."""
    cam, lib = world
    T_wc = rgbd.scene_camera()
    cam.place("red board", [0.50, 0.08, rgbd.TABLE_HEIGHT], [0, 0, np.sin(0.2), np.cos(0.2)])
    cam.place("hammer", [0.45, -0.15, rgbd.TABLE_HEIGHT])
    try:
        xyz, rgb = cam.capture(T_wc, np.random.default_rng(20))
    finally:
        for n in ("red board", "hammer"):
            cam.hide(n)
    asked = []
    dets, memory = OB.recognize_with_memory(xyz, rgb, T_wc, lib, OB.SceneMemory(), seed=0,
                                            should_stop=lambda: asked.append(1) and False)
    plain, _ = OB.recognize_with_memory(xyz, rgb, T_wc, lib, OB.SceneMemory(), seed=0)
    assert [(d.name, d.T_world_object.tolist()) for d in dets] == [
        (d.name, d.T_world_object.tolist()) for d in plain]
    assert sorted(d.name for d in dets) == ["hammer", "red board"] and len(asked) >= 2
    for after in (1, len(asked) - 1):    # stopped at the second ask, and at the last
        calls = []
        with pytest.raises(OB.RecognitionStopped, match="stopped while"):
            OB.recognize_with_memory(xyz, rgb, T_wc, lib, OB.SceneMemory(), seed=0,
                                     should_stop=lambda: calls.append(1) or len(calls) > after)
        assert len(calls) == after + 1          # nothing was searched after the stop
    with pytest.raises(OB.RecognitionStopped, match="confirming the remembered"):
        OB.recognize_with_memory(xyz, rgb, T_wc, lib, memory, seed=0, should_stop=lambda: True)


def test_same_points_tells_a_rescan_from_a_changed_set():
    rng = np.random.default_rng(0)
    block = np.c_[rng.uniform(0, 0.05, (400, 2)), np.full(400, 0.02)]
    rescan = block + rng.normal(0, 0.002, block.shape)
    assert OB._same_points(block, rescan)
    nut = np.c_[rng.uniform(0.02, 0.03, (30, 2)), np.full(30, 0.032)]
    assert not OB._same_points(block, np.r_[rescan, nut])        # something set on it
    assert not OB._same_points(block, rescan + [0.01, 0, 0])     # moved 1 cm
    assert not OB._same_points(block, rescan[:300])              # a part hidden



def test_kabsch_2d_is_the_svd_solution_without_its_reflection():
    rng = np.random.default_rng(0)
    mirrored = 0
    for _ in range(20):
        a = rng.normal(size=(40, 2))
        ang = rng.uniform(-np.pi, np.pi)
        R = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
        if rng.uniform() < 0.5:         # a mirror image: a reflection fits best, det H < 0,
            a_ = a * [1, -1]            # and the rotation must stay proper
        else:
            a_ = a
        b = a_ @ R.T + rng.uniform(-1, 1, 2) + rng.normal(0, 0.3, a.shape)
        got_ang, got_R, got_t = OB._kabsch_2d(a, b)
        H = (a - a.mean(0)).T @ (b - b.mean(0))
        U, _, Vt = np.linalg.svd(H)
        want = Vt.T @ np.diag([1.0, np.sign(np.linalg.det(Vt.T @ U.T))]) @ U.T
        mirrored += np.linalg.det(H) < 0
        assert np.allclose(got_R, want, atol=1e-12)
        assert np.isclose(np.linalg.det(got_R), 1.0)
        assert np.isclose(np.arctan2(got_R[1, 0], got_R[0, 0]), got_ang)
        assert np.allclose(got_t, b.mean(0) - want @ a.mean(0), atol=1e-12)
    assert mirrored >= 5
    # noise-free: the motion itself
    a = rng.normal(size=(10, 2))
    R = np.array([[np.cos(0.7), -np.sin(0.7)], [np.sin(0.7), np.cos(0.7)]])
    ang, got_R, t = OB._kabsch_2d(a, a @ R.T + [0.1, -0.2])
    assert np.isclose(ang, 0.7) and np.allclose(t, [0.1, -0.2])


def test_start_scores_tell_a_thin_part_from_the_bare_table_beside_it():
    """:func:`_start_scores` on arrays: an 8 mm plate (a wrench's height) lying on a table seen
    from 45° above. Its true pose must score well above the same pose moved onto bare table;
    at a tolerance above its height (1 cm, twice the depth tolerance) the table 8 mm below the
    moved plate counted as support, and both scored alike."""
    z = np.array([0.0, -np.sqrt(0.5), -np.sqrt(0.5)])       # table normal, camera frame
    ex = np.array([1.0, 0.0, 0.0])
    ey = np.cross(z, ex)
    c0 = np.array([0.0, 0.0, 0.9])
    g = np.arange(-0.25, 0.25, 0.002)
    u, v = (a.ravel() for a in np.meshgrid(g, g))
    under = (np.abs(u) < 0.09) & (np.abs(v) < 0.02)
    table = c0 + u[~under, None] * ex + v[~under, None] * ey
    top = c0 + u[under, None] * ex + v[under, None] * ey + 0.008 * z
    scene = OB._SceneDepth(np.concatenate([table, top]))
    # the plate's template: its top and its four sides, outward normals
    gu, gv = np.arange(-0.09, 0.0901, 0.0025), np.arange(-0.02, 0.0201, 0.0025)
    tu, tv = (a.ravel() for a in np.meshgrid(gu, gv))
    parts = [(np.stack([tu, tv, np.full_like(tu, 0.008)], 1), [0, 0, 1])]
    for h in (0.002, 0.006):
        parts += [(np.stack([gu, np.full_like(gu, s * 0.02), np.full_like(gu, h)], 1), [0, s, 0])
                  for s in (-1, 1)]
        parts += [(np.stack([np.full_like(gv, s * 0.09), gv, np.full_like(gv, h)], 1), [s, 0, 0])
                  for s in (-1, 1)]
    xyz = np.concatenate([p for p, _ in parts])
    normals = np.concatenate([np.tile(n, (len(p), 1)) for p, n in parts]).astype(float)
    t = _array_template("plate", xyz, normals, 0.005)
    T_true = np.eye(4)
    T_true[:3, :3] = np.stack([ex, ey, z], 1)
    T_true[:3, 3] = c0
    beside = T_true.copy()
    beside[:3, 3] += 0.06 * ey
    tol = OB.RecognizerConfig().depth_tolerance
    right, wrong = OB._start_scores(t, [T_true, beside], scene, tol)
    assert right > 50 and wrong < 0.5 * right, (right, wrong)


def test_planar_icp_matches_the_side_the_sensor_sees():
    """:func:`_planar_icp` on arrays: a 14 × 2.6 × 20 cm slab (a G clamp's size) standing on a
    table seen from 45° above; the scene holds only its sides that face the sensor. From a
    start 6 mm and 4° off it must refine to within 3 mm and 1°: matching the far side's
    keypoints too (to the near side's points) left it 2.2° turned."""
    xyz, normals = _box([0.14, 0.026, 0.2], 41)
    t = _array_template("slab", xyz, normals, 0.006)
    z = np.array([0.0, -np.sqrt(0.5), -np.sqrt(0.5)])        # table normal, camera frame
    x = np.array([np.cos(0.3), np.sin(0.3) * np.sqrt(0.5), -np.sin(0.3) * np.sqrt(0.5)])
    T_true = np.eye(4)
    T_true[:3, :3] = np.stack([x, np.cross(z, x), z], 1)
    T_true[:3, 3] = [0.0, 0.0, 0.9]
    plane = pc.Plane(z, -float(z @ T_true[:3, 3]), 0)
    p = xyz @ T_true[:3, :3].T + T_true[:3, 3]
    seen = p[np.einsum("ij,ij->i", normals @ T_true[:3, :3].T, p) < 0]
    a = np.radians(4.0)
    turn = np.eye(4)
    turn[:3, :3] = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    start = T_true @ turn
    start[:3, 3] += 0.006 * x
    T, _ = OB._planar_icp(t, cKDTree(seen), seen, start, plane)
    assert np.linalg.norm(T[:3, 3] - T_true[:3, 3]) < 0.003
    assert np.degrees(np.arccos(np.clip((np.trace(T[:3, :3].T @ T_true[:3, :3]) - 1) / 2, -1, 1))) < 1.0
