"""What the robot's world needs beyond the arm (ch. 6): the kinesthetic (scaffolding)
demonstrations of each basic action, the tools' mounts on the gripper, and what an action does to
a part — with the tolerances that decide whether it worked, each from the parts' geometry.

Poses are 4×4 in Baxter's base frame; an object's frame is its catalog base frame (centre of its
base, z up). The gripper points down (its z axis along −z of the world) for every overhead grasp.

Tolerances (the geometry behind each):
- grasp: the standard narrow fingers open to 40 mm; an object w wide where it is held (the
  hammer's 25 mm handle, the bolt's 10 mm shaft) is caught when the gripper is within
  (40 − w)/2 mm of its grip point sideways and 15 mm vertically;
- insert: a square hole of 12 mm takes the 10 mm bolt shaft (6 mm screw) with a 2 mm chamfer:
  the part drops in when its axis is within (12 − d)/2 + 2 mm of the hole's centre;
- align (nut on bolt): the nut's 10.5 mm bore over the 10 mm bolt, 2 mm chamfer: 2.25 mm;
- hammer: the 30 × 35 mm face hits the 18 mm bolt head when within 15 − 9 + 9 = 15 mm;
- screwdriver: the tip seats in the 6 mm-wide cross when within 2.5 mm;
- wrench: the jaw slides over the bolt head when within 3 mm.
An action that misses leaves the part as it was (a drop lands the part where it was let go).
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from . import catalog
from .baxter import pose as T   # 4×4 from a position and a rotation
from .scenario import BOLT_STANDS_OUT, HOLES

R_DOWN = Rotation.from_euler("x", np.pi).as_matrix()   # gripper z pointing down
FINGER_OPENING_M = 0.040
#: the tools are fixed to the gripper (6.2): the working point lies this far below the gripper
#: frame's origin, on its z axis
TOOL_TIP_M = {"hammer": 0.14, "screwdriver": 0.20, "wrench": 0.10}
GRASP_Z_TOL_M = 0.015
INSERT_TOL_M = {"bolt": 0.001 + 0.002, "screw": 0.003 + 0.002}
ALIGN_TOL_M = 0.00225
HAMMER_TOL_M = 0.015
SCREWDRIVER_TOL_M = 0.0025
WRENCH_TOL_M = 0.003
HAMMER_DRIVE_M = 0.012        # one strike drives the bolt this far (34 mm: three strikes)
SCREW_TURN_DRIVE_M = 0.015 / 8   # one screwdriving action: half a turn, 15 mm in eight (6.3.2)
WRENCH_TURN_DEG = 30.0
DEMO_RATE_HZ = 20.0           # kinesthetic demonstrations sampled at 20 Hz: 2.5-4.5 s each
#: a reproduced path's points are played at the demonstrations' mean pace (70 samples at 20 Hz
#: over 40 points): the motion's real duration, against which execution speed is measured
PATH_POINT_S = 70 / DEMO_RATE_HZ / 40


def _yaw(a: float) -> np.ndarray:
    return Rotation.from_euler("z", a).as_matrix()


def grip_point(name: str) -> np.ndarray:
    """Where the gripper holds object ``name`` (its frame): the catalog's grip, or the top."""
    o = catalog.get(name)
    g = np.array(o.grip, float)
    return g if g.any() else np.array([0.0, 0.0, o.size[2]])


def grip_width(name: str) -> float:
    """How wide the object is where the fingers close on it: the primitive at the grip point
    (a hammer's handle, a bolt's shaft), across its narrow horizontal side."""
    g = grip_point(name)
    best = None
    for p in catalog.shapes(name):
        c = np.array(p.at, float)
        if p.kind == "box":
            half = np.array(p.dims, float) / 2
            inside = np.all(np.abs(g - c) <= half + 1e-3)
            w = float(min(p.dims[0], p.dims[1]))
        else:
            r, length, axis = p.dims
            ax = 2 if axis == "z" else 0
            d = g - c
            along = abs(d[ax])
            radial = np.linalg.norm(np.delete(d, ax))
            inside = along <= length / 2 + 1e-3 and radial <= r + 1e-3
            w = 2 * r
        if inside and (best is None or w < best):
            best = w
    return best if best is not None else float(min(catalog.get(name).size[:2]))


def grasp_pose(name: str) -> np.ndarray:
    """The gripper's pose in the object's frame when it holds it (overhead, fingers across)."""
    return T(grip_point(name), R_DOWN)


def seated_pose(part: str, action: str, reference: str = "red board") -> np.ndarray | None:
    """Where an insert/align puts ``part`` in the reference's frame (Table 5.4's states: the bolt
    34 mm proud in hole 0, the nut on the board over hole 1, the screw 20 mm proud in hole 1,
    through the nut)."""
    holes = HOLES.get(reference, HOLES["red board"])
    h = catalog.get(reference).size[2]
    if action == "inserting" and part == "bolt":
        return T([*holes[0], h + BOLT_STANDS_OUT])
    if action == "inserting" and part == "screw":
        return T([*holes[1], h + 0.02])
    if action == "aligning" and part == "nut":
        return T([*holes[1], h])
    return None


def tip_goal(action: str, part: str) -> np.ndarray:
    """The tool's working point at contact, in the part's frame (the top of the bolt / screw)."""
    return np.array([0.0, 0.0, catalog.get(part).size[2]])


def action_goal(action: str, obj: str) -> np.ndarray:
    """The gripper's pose at the end of a demonstration, in the action's frame."""
    if action == "grasping":
        return grasp_pose(obj)
    if action in ("inserting", "aligning"):   # frame: the part's goal pose; the part held
        return grasp_pose(obj)
    tool = {"hammering": "hammer", "screwing": "screwdriver", "wrenching": "wrench"}[action]
    tip = tip_goal(action, obj)
    G = T(tip + [0.0, 0.0, TOOL_TIP_M[tool]], R_DOWN)
    if action == "screwing":     # the wrist turns while pressing (half a turn of the screw)
        G[:3, :3] = _yaw(np.pi / 2) @ R_DOWN
    if action == "wrenching":
        G[:3, :3] = _yaw(np.deg2rad(WRENCH_TURN_DEG)) @ R_DOWN
    return G


def _min_jerk(s: np.ndarray) -> np.ndarray:
    return 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5


def demonstrations(action: str, obj: str, n: int, rng: np.random.Generator) -> list[np.ndarray]:
    """``n`` kinesthetic demonstrations (6.2: the arm guided to the goal from varied initial
    poses): start 8 cm around and 12-20 cm above the goal, turned up to 20° and tilted up to 8°;
    a minimum-jerk approach to 6 cm above the goal, then down to it (a strike for the hammer, a
    turn for the screwdriver and wrench); a guide's pace that varies (50-90 samples, a time warp),
    and 1 mm / 1° of hand tremor. Each (T_i, 4, 4), gripper poses in the action's frame."""
    goal = action_goal(action, obj)
    out = []
    for _ in range(n):
        p0 = goal[:3, 3] + [rng.uniform(-0.08, 0.08), rng.uniform(-0.08, 0.08),
                            rng.uniform(0.12, 0.20)]
        tilt_axis = rng.normal(0, 1, 2)
        tilt_axis /= max(np.linalg.norm(tilt_axis), 1e-9)
        R0 = (Rotation.from_euler("z", rng.uniform(-20, 20), degrees=True)
              * Rotation.from_rotvec(np.r_[tilt_axis, 0.0] * np.deg2rad(rng.uniform(0, 8)))
              * Rotation.from_matrix(R_DOWN))
        R_goal = Rotation.from_matrix(goal[:3, :3])
        R_above = Rotation.from_matrix(R_DOWN if action in ("screwing", "wrenching")
                                       else goal[:3, :3])
        via = goal[:3, 3] + [0.0, 0.0, 0.06]
        m = int(rng.integers(50, 91))
        u = np.linspace(0, 1, m) ** rng.uniform(0.85, 1.15)       # the guide's pace
        split = rng.uniform(0.55, 0.7)
        Ts = []
        for s in u:
            if s < split:
                a = _min_jerk(s / split)
                p = p0 + (via - p0) * a
                R = Slerp([0, 1], Rotation.concatenate([R0, R_above]))([a])[0]
            else:
                a = _min_jerk((s - split) / (1 - split))
                p = via + (goal[:3, 3] - via) * a
                R = Slerp([0, 1], Rotation.concatenate([R_above, R_goal]))([a])[0]
            R = Rotation.from_rotvec(rng.normal(0, np.deg2rad(1.0) / np.sqrt(3), 3)) * R
            Ts.append(T(p + rng.normal(0, 0.001 / np.sqrt(3), 3), R.as_matrix()))
        out.append(np.stack(Ts))
    return out


# --- what the actions do to the parts -----------------------------------------------------------

def lateral(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(np.asarray(a)[:2] - np.asarray(b)[:2]))


def grasp_caught(T_gripper: np.ndarray, T_obj: np.ndarray, name: str) -> bool:
    g = T_obj @ np.r_[grip_point(name), 1.0]
    width = grip_width(name)
    return (lateral(T_gripper[:3, 3], g[:3]) <= (FINGER_OPENING_M - width) / 2
            and abs(T_gripper[2, 3] - g[2]) <= GRASP_Z_TOL_M)


def seat_or_drop(part: str, action: str, T_part: np.ndarray, T_ref: np.ndarray,
                 reference: str, table_z: float) -> tuple[np.ndarray, bool]:
    """Let go of ``part`` (held at ``T_part``) over the reference: seated at its hole (True) when
    within the tolerance, else it drops onto whatever is below (False)."""
    goal = seated_pose(part, action, reference)
    if goal is not None:
        W = T_ref @ goal
        tol = ALIGN_TOL_M if action == "aligning" else INSERT_TOL_M.get(part, 0.003)
        if lateral(T_part[:3, 3], W[:3, 3]) <= tol and -0.01 <= T_part[2, 3] - W[2, 3] <= 0.04:
            yaw = Rotation.from_matrix(T_part[:3, :3]).as_euler("zyx")[0]
            return T(W[:3, 3], _yaw(yaw)), True
    yaw = Rotation.from_matrix(T_part[:3, :3]).as_euler("zyx")[0]
    local = np.linalg.inv(T_ref) @ np.r_[T_part[:3, 3], 1.0]
    sx, sy, sz = catalog.get(reference).size
    z = (T_ref @ np.r_[local[:2], sz, 1.0])[2] if abs(local[0]) <= sx / 2 and \
        abs(local[1]) <= sy / 2 else table_z
    return T([*T_part[:2, 3], z], _yaw(yaw)), False


def tool_effect(action: str, tool_tip: np.ndarray, T_part: np.ndarray, T_ref: np.ndarray,
                part: str, reference: str) -> tuple[np.ndarray, bool, bool]:
    """One repetition of a tool action with the tool's working point at ``tool_tip`` (world):
    the part's new pose, whether the tool engaged, and whether the part was already at its stop
    (what a force/torque sensor feels: the bolt no longer gives under the hammer, the screw's
    torque rises)."""
    top = T_part @ np.r_[0.0, 0.0, catalog.get(part).size[2], 1.0]
    d = lateral(tool_tip, top[:3])
    near = abs(tool_tip[2] - top[2]) <= 0.01
    out = T_part.copy()
    h = catalog.get(reference).size[2]
    local = np.linalg.inv(T_ref) @ T_part
    if action == "hammering" and near and d <= HAMMER_TOL_M:
        at_stop = local[2, 3] <= h + 1e-6
        local[2, 3] = max(h, local[2, 3] - HAMMER_DRIVE_M)
        return T_ref @ local, True, at_stop
    if action == "screwing" and near and d <= SCREWDRIVER_TOL_M:
        at_stop = local[2, 3] <= h + 0.005 + 1e-6
        if not at_stop:
            local[2, 3] = max(h + 0.005, local[2, 3] - SCREW_TURN_DRIVE_M)
            local[:3, :3] = _yaw(np.pi) @ local[:3, :3]   # "the screw rotates 180°" (6.3.2)
        return T_ref @ local, True, at_stop
    if action == "wrenching" and near and d <= WRENCH_TOL_M:
        local[:3, :3] = _yaw(np.deg2rad(WRENCH_TURN_DEG)) @ local[:3, :3]
        return T_ref @ local, True, False
    return out, False, False
