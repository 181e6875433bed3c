"""The robot world of ch. 6: the real Rethink Baxter (``baxter_description`` from the
``example-robot-data`` package) in pybullet DIRECT, a table, and the catalog's parts and tools as
collision bodies. The world frame is Baxter's base frame. Motion is kinematic (joint states are
set, as a position-controlled arm follows its commands); what an action does to a part is
:mod:`pad.sims.robot_tasks`' business, not the physics engine's.

IK: pybullet's ``calculateInverseKinematics`` with 200 iterations and a tight residual, repeated
from the reached configuration until the gripper is within 0.1 mm (the default 20 iterations
miss by 7–17 mm, BRIEF); :meth:`BaxterWorld.ik` reports the remaining position and orientation
error, so an unreachable pose is an IK failure, never a silent miss.
"""
from __future__ import annotations

import hashlib
import os
import re
import sysconfig
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from . import catalog

ARM_JOINTS = {"left": ("left_s0", "left_s1", "left_e0", "left_e1", "left_w0", "left_w1",
                       "left_w2"),
              "right": ("right_s0", "right_s1", "right_e0", "right_e1", "right_w0", "right_w1",
                        "right_w2")}
END_EFFECTOR = {"left": "left_gripper", "right": "right_gripper"}
#: a relaxed, elbow-up configuration above the table (the IK's rest pose, the arm's start)
NEUTRAL = (0.0, -0.55, 0.0, 0.75, 0.0, 1.26, 0.0)
TABLE_TOP_Z = -0.18          # [m] in the base frame (Baxter's base is about 0.9 m above the floor)
TABLE_CENTER = (0.80, 0.15)  # [m] the table's centre, in front of the left arm
TABLE_HALF = (0.40, 0.60, 0.02)
IK_TOLERANCE_M = 0.002       # an IK solution farther than this from the goal is a failure
IK_TOLERANCE_DEG = 2.0


@contextmanager
def _quiet_c_output():
    """pybullet's C code prints URDF warnings ("No inertial data for link") straight to the
    process's stdout, past Python: silence file descriptors 1 and 2 while it loads."""
    import os
    import sys

    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        os.dup2(null, 2)
        yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, null):
            os.close(fd)


class URDFMissing(RuntimeError):
    """example-robot-data (the Baxter URDF) is not installed."""


@lru_cache(maxsize=1)
def baxter_urdf() -> Path:
    """The Baxter URDF with package:// paths resolved and the visual meshes dropped (DIRECT mode
    renders nothing; the collision meshes stay)."""
    root = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix/share/example-robot-data/robots"
    src = root / "baxter_description" / "urdf" / "baxter.urdf"
    if not src.is_file():
        raise URDFMissing(f"{src}: not found — install example-robot-data "
                          "(`pip install example-robot-data`, about 130 MB)")
    text = src.read_text().replace("package://example-robot-data/robots/", f"{root}/")
    text = re.sub(r"<visual>.*?</visual>", "", text, flags=re.S)
    return _cached_file(text, "baxter-{}.urdf")


def _cached_file(text: str, name: str) -> Path:
    """``text`` in a file named by its content hash under the user's cache directory
    (``$XDG_CACHE_HOME/pad`` or ``~/.cache/pad``), written once and shared by every process:
    a temporary directory per process (as before) left one 39 KB directory behind per robot
    process, 60 of them after a day of runs."""
    fname = name.format(hashlib.sha256(text.encode()).hexdigest()[:16])
    roots = (Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "pad",
             Path(tempfile.gettempdir()) / f"pad-cache-{os.getuid()}")   # read-only home
    for root in roots:
        out = root / fname
        if out.is_file():
            return out
        try:
            root.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=root, prefix=".part-")
            with os.fdopen(fd, "w") as f:
                f.write(text)
            os.replace(tmp, out)      # atomic: a process loading it never sees half a file
            return out
        except OSError:
            continue
    raise OSError(f"cannot write {fname} under {' or '.join(map(str, roots))}")


def pose(p, R=None) -> np.ndarray:
    """4×4 from a position and a rotation (3×3, scipy Rotation or None = identity)."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R.as_matrix() if isinstance(R, Rotation) else np.asarray(R, float)
    T[:3, 3] = p
    return T


@dataclass
class IKResult:
    q: np.ndarray
    pos_error_m: float
    rot_error_deg: float

    @property
    def ok(self) -> bool:
        return self.pos_error_m <= IK_TOLERANCE_M and self.rot_error_deg <= IK_TOLERANCE_DEG


class BaxterWorld:
    """Baxter, a table and ``objects`` (name → 4×4 pose in the base frame) in pybullet DIRECT."""

    def __init__(self, objects: dict[str, np.ndarray], arm: str = "left", work_table: bool = True):
        with _quiet_c_output():   # its import prints the build time
            import pybullet as pb

        if arm not in ARM_JOINTS:
            raise ValueError(f"arm {arm!r} is not 'left' or 'right'")
        self.pb, self.arm = pb, arm
        urdf = baxter_urdf()
        with _quiet_c_output():
            self.client = pb.connect(pb.DIRECT)
            self.robot = pb.loadURDF(str(urdf), useFixedBase=True, physicsClientId=self.client)
        names = {pb.getJointInfo(self.robot, j, physicsClientId=self.client)[1].decode(): j
                 for j in range(pb.getNumJoints(self.robot, physicsClientId=self.client))}
        links = {pb.getJointInfo(self.robot, j, physicsClientId=self.client)[12].decode(): j
                 for j in range(pb.getNumJoints(self.robot, physicsClientId=self.client))}
        self._names, self._links = names, links
        self.movable = [j for j in range(pb.getNumJoints(self.robot, physicsClientId=self.client))
                        if pb.getJointInfo(self.robot, j, physicsClientId=self.client)[2]
                        != pb.JOINT_FIXED]
        self.select_arm(arm)
        self.set_q(np.array(NEUTRAL))
        self.table = None
        if work_table:
            half = TABLE_HALF
            col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half,
                                          physicsClientId=self.client)
            self.table = pb.createMultiBody(0, col,
                                            basePosition=(*TABLE_CENTER, TABLE_TOP_Z - half[2]),
                                            physicsClientId=self.client)
        self.bodies = {n: self._body(n, T) for n, T in objects.items()}

    # --- bodies ------------------------------------------------------------------------------------
    def _body(self, name: str, T: np.ndarray) -> int:
        pb, c = self.pb, self.client
        shapes, frames = [], []
        for prim in catalog.shapes(name):
            if prim.kind == "box":
                shapes.append(pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[d / 2 for d in
                                                                                prim.dims],
                                                      physicsClientId=c))
                frames.append((prim.at, (0, 0, 0, 1)))
            else:
                r, length, axis = prim.dims
                shapes.append(pb.createCollisionShape(pb.GEOM_CYLINDER, radius=r, height=length,
                                                      physicsClientId=c))
                q = (0, 0, 0, 1) if axis == "z" else tuple(Rotation.from_euler(
                    "y", 90, degrees=True).as_quat())
                frames.append((prim.at, q))
        body = pb.createMultiBody(
            0, -1, linkMasses=[0] * len(shapes), linkCollisionShapeIndices=shapes,
            linkVisualShapeIndices=[-1] * len(shapes),
            linkPositions=[f[0] for f in frames], linkOrientations=[f[1] for f in frames],
            linkInertialFramePositions=[(0, 0, 0)] * len(shapes),
            linkInertialFrameOrientations=[(0, 0, 0, 1)] * len(shapes),
            linkParentIndices=[0] * len(shapes), linkJointTypes=[pb.JOINT_FIXED] * len(shapes),
            linkJointAxis=[(0, 0, 1)] * len(shapes), physicsClientId=c)
        self._place(body, T)
        return body

    def add_box(self, name: str, half_extents, T: np.ndarray) -> None:
        """A box body ``name`` (half extents [m]) at pose ``T`` — e.g. ch. 2's dummy table."""
        pb = self.pb
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=list(half_extents),
                                      physicsClientId=self.client)
        self.bodies[name] = pb.createMultiBody(0, col, physicsClientId=self.client)
        self._place(self.bodies[name], np.asarray(T, float))

    def _place(self, body: int, T: np.ndarray) -> None:
        self.pb.resetBasePositionAndOrientation(
            body, T[:3, 3].tolist(), Rotation.from_matrix(T[:3, :3]).as_quat().tolist(),
            physicsClientId=self.client)

    def object_pose(self, name: str) -> np.ndarray:
        p, q = self.pb.getBasePositionAndOrientation(self.bodies[name], physicsClientId=self.client)
        return pose(p, Rotation.from_quat(q))

    def set_object_pose(self, name: str, T: np.ndarray) -> None:
        self._place(self.bodies[name], np.asarray(T, float))

    def object_poses(self) -> dict[str, np.ndarray]:
        return {n: self.object_pose(n) for n in self.bodies}

    # --- the arm -----------------------------------------------------------------------------------
    def select_arm(self, arm: str) -> None:
        """Make ``arm`` ("left" or "right") the one :meth:`set_q`, :meth:`q`,
        :meth:`gripper_pose` and :meth:`ik` act on; the other keeps its joint angles."""
        if arm not in ARM_JOINTS:
            raise ValueError(f"arm {arm!r} is not 'left' or 'right'")
        pb = self.pb
        self.arm = arm
        self.joints = [self._names[n] for n in ARM_JOINTS[arm]]
        self.ee = self._links[END_EFFECTOR[arm]]
        info = [pb.getJointInfo(self.robot, j, physicsClientId=self.client) for j in self.joints]
        self.lower = np.array([i[8] for i in info])
        self.upper = np.array([i[9] for i in info])

    def set_q(self, q: np.ndarray) -> None:
        for j, v in zip(self.joints, q):
            self.pb.resetJointState(self.robot, j, float(v), physicsClientId=self.client)

    def q(self) -> np.ndarray:
        return np.array([self.pb.getJointState(self.robot, j, physicsClientId=self.client)[0]
                         for j in self.joints])

    def gripper_pose(self) -> np.ndarray:
        s = self.pb.getLinkState(self.robot, self.ee, computeForwardKinematics=True,
                                 physicsClientId=self.client)
        return pose(s[4], Rotation.from_quat(s[5]))

    def ik(self, T_goal: np.ndarray, rounds: int = 10, tol_m: float = 1e-4,
           restarts: int = 6) -> IKResult:
        """Joint angles putting the gripper at ``T_goal``; the arm is left there. Each round is
        pybullet's damped IK (200 iterations, null space toward :data:`NEUTRAL` within the joint
        limits) started where the last one ended; if that settles away from the goal (a local
        minimum of the orientation), it starts again from the neutral pose and then from
        ``restarts`` configurations drawn with a fixed seed — the same goal, the same answer."""
        start = self.q()
        best = self._ik_from(T_goal, start, rounds, tol_m)
        rng = np.random.default_rng(0)
        for k in range(restarts + 1):
            if best.ok:
                break
            q0 = np.array(NEUTRAL) if k == 0 else rng.uniform(self.lower, self.upper)
            r = self._ik_from(T_goal, q0, rounds, tol_m)
            if (r.ok, -r.pos_error_m - 0.001 * r.rot_error_deg) > (
                    best.ok, -best.pos_error_m - 0.001 * best.rot_error_deg):
                best = r
        self.set_q(best.q)
        return best

    def _ik_from(self, T_goal, q0, rounds, tol_m) -> IKResult:
        pb = self.pb
        goal_q = Rotation.from_matrix(T_goal[:3, :3]).as_quat().tolist()
        goal_p = np.asarray(T_goal[:3, 3], float)
        n = len(self.movable)
        lo, hi, rest = [-10.0] * n, [10.0] * n, [0.0] * n
        for i, j in enumerate(self.movable):
            if j in self.joints:
                k = self.joints.index(j)
                lo[i], hi[i], rest[i] = self.lower[k], self.upper[k], NEUTRAL[k]
        ranges = [h - l for l, h in zip(lo, hi)]
        self.set_q(q0)
        # a goal near where the gripper is (the next point of a path) needs no basin search
        near = np.linalg.norm(self.gripper_pose()[:3, 3] - goal_p) < 0.05
        for r in range(2 if near else 0, rounds):
            # the null space (toward NEUTRAL, within the limits) finds the basin; plain damped
            # least squares from there reaches the goal to 0.1 mm (the null-space solve alone
            # stops 1-3 mm short)
            kw = (dict(lowerLimits=lo, upperLimits=hi, jointRanges=ranges, restPoses=rest)
                  if r < 2 else {})
            sol = pb.calculateInverseKinematics(
                self.robot, self.ee, goal_p.tolist(), goal_q, maxNumIterations=200,
                residualThreshold=1e-5, physicsClientId=self.client, **kw)
            q = dict(zip(self.movable, sol))
            self.set_q(np.clip([q[j] for j in self.joints], self.lower, self.upper))
            T = self.gripper_pose()
            if (np.linalg.norm(T[:3, 3] - goal_p) < tol_m and np.degrees(Rotation.from_matrix(
                    T[:3, :3].T @ T_goal[:3, :3]).magnitude()) < 0.25):
                break
        T = self.gripper_pose()
        R_err = Rotation.from_matrix(T[:3, :3].T @ T_goal[:3, :3]).magnitude()
        return IKResult(self.q(), float(np.linalg.norm(T[:3, 3] - goal_p)),
                        float(np.degrees(R_err)))

    def close(self) -> None:
        try:
            self.pb.disconnect(self.client)
        except Exception:
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
