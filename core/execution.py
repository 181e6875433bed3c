"""Executing a skill script (ch. 6): basic actions learned by scaffolding, reproduced relative to a
tracked part (Eq. 6.5), the assembly state mapped into the marker frames (Eq. 6.6, 6.7), and each
action repeated until the state is reached (6.3: the dissertation hammers three times and
screwdrives eight).

Pure: a step talks to the robot through the small :class:`Robot` protocol (track a part through
its markers, follow a gripper path, grasp, release, attach a tool), which the simulated Baxter of
:mod:`pad.execution` implements — and a real one could.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np
from scipy.spatial.transform import Rotation

from .calibration import invert as _inv
from .gmr import TrajectoryGMR

STEPS = 40                      # 6.2: each demonstration normalised to 40 steps
COMPONENTS = 3                  # 6.2: a GMM of three components
#: which frame each basic action's gripper path is learned in: the part P1 itself, or P1's goal
#: pose on P2 (where S' puts it)
ACTION_FRAME = {"grasping": "part", "inserting": "target", "aligning": "target",
                "hammering": "part", "screwing": "part", "wrenching": "part"}
TOOL_OF = {"hammering": "hammer", "screwing": "screwdriver", "wrenching": "wrench"}
#: repetitions allowed before "state not reached" (the dissertation needed 3 strikes, 8 turns)
MAX_REPEATS = {"inserting": 3, "aligning": 3, "hammering": 6, "screwing": 12, "wrenching": 3}
STATE_TOL_M, STATE_TOL_DEG = 0.005, 10.0
FAILURES = ("missed grasp", "missed slot", "state not reached", "IK failure", "not tracked",
            "refused")


# --- frames (Eq. 6.5-6.7) ----------------------------------------------------------------------

def marker_state(S: np.ndarray, T_r2a: np.ndarray, T_p2a: np.ndarray) -> np.ndarray:
    """Eq. 6.7 with the model frames as the registration's: S' = T_r2a⁻¹ · S · T_p2a — the
    part's marker frame in the reference's marker frame, from the state S between the 3D models
    (5.3.1) and each part's model-to-marker transform (T_x2a: the marker's pose in the model)."""
    return _inv(T_r2a) @ np.asarray(S, float) @ T_p2a


def carried_marker_state(S_prev_marker: np.ndarray, T_ri: np.ndarray, T_pi: np.ndarray,
                         T_r2a: np.ndarray, T_p2a: np.ndarray) -> np.ndarray:
    """Eq. 6.6 (same models as step i − 1): S'_i = (T_ri · T_r2a)⁻¹ · S'_{i−1} · T_pi · T_p2a,
    with T_ri, T_pi the pose changes of the reference and the part models between the steps, as
    the dissertation writes it. The executor does not need it: a script's S_i already carries the
    chain (the registrar applied Eq. 5.10), so Eq. 6.7 maps each step's state on its own."""
    return _inv(T_ri @ T_r2a) @ S_prev_marker @ T_pi @ T_p2a


def goal_pose(T_base_ref_marker: np.ndarray, S_marker: np.ndarray,
              T_p2a: np.ndarray) -> np.ndarray:
    """Where P1's model frame must be in the base frame for the state S' to hold, given P2's
    tracked marker pose: T_base_p1 = T_base_ref_marker · S' · T_p2a⁻¹."""
    return T_base_ref_marker @ S_marker @ _inv(T_p2a)


def state_error(S_meas: np.ndarray, S_goal: np.ndarray, axis_free: bool) -> tuple[float, float]:
    """(translation [m], rotation [deg]) between two states; with ``axis_free`` (a part
    symmetric about its z axis whose turn the state leaves open) the rotation about z is not
    counted."""
    dt = float(np.linalg.norm(S_meas[:3, 3] - S_goal[:3, 3]))
    if axis_free:
        a, b = S_meas[:3, 2], S_goal[:3, 2]
        dr = float(np.degrees(np.arccos(np.clip(a @ b, -1.0, 1.0))))
    else:
        dr = float(np.degrees(Rotation.from_matrix(S_meas[:3, :3].T @ S_goal[:3, :3]).magnitude()))
    return dt, dr


# --- basic actions: scaffolding → GMM/GMR → reproduction (6.2, Eq. 6.5) --------------------------

def pose_to_vector(T: np.ndarray, R_nominal: np.ndarray) -> np.ndarray:
    """(x, y, z, roll, pitch, yaw): position, and the rotation away from ``R_nominal`` (the
    overhead grasp) as roll/pitch/yaw — small angles, so no wrap-around (Fig. 6.11)."""
    dev = Rotation.from_matrix(R_nominal.T @ T[:3, :3]).as_euler("xyz")
    return np.concatenate([T[:3, 3], dev])


def vector_to_pose(v: np.ndarray, R_nominal: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R_nominal @ Rotation.from_euler("xyz", v[3:6]).as_matrix()
    T[:3, 3] = v[:3]
    return T


@dataclass
class BasicAction:
    """One basic action on one object (``"hammering:bolt"``): a GMR over the gripper's pose in
    the action's frame (``ACTION_FRAME``)."""

    name: str
    model: TrajectoryGMR
    R_nominal: np.ndarray

    @classmethod
    def learn(cls, name: str, demos: list[np.ndarray], R_nominal: np.ndarray,
              seed: int = 0) -> "BasicAction":
        """``demos``: each a (T_i, 4, 4) sequence of gripper poses in the action's frame."""
        vecs = [np.stack([pose_to_vector(T, R_nominal) for T in d]) for d in demos]
        model = TrajectoryGMR(COMPONENTS, steps=STEPS, seed=seed).fit(vecs)
        return cls(name, model, R_nominal)

    def path(self) -> tuple[np.ndarray, np.ndarray]:
        """The generalised path in the action's frame, (STEPS, 4, 4), and its σ per dimension."""
        mean, cov = self.model.predict()
        return (np.stack([vector_to_pose(v, self.R_nominal) for v in mean]),
                np.sqrt(np.diagonal(cov, axis1=1, axis2=2)))

    def reproduce(self, T_base_frame: np.ndarray) -> np.ndarray:
        """Eq. 6.5: the path in the base frame, for the frame's newly tracked pose:
        T_base_gripper = T_base_frame · T_frame_gripper."""
        return np.einsum("ij,njk->nik", T_base_frame, self.path()[0])


# --- one script step ----------------------------------------------------------------------------

class Robot(Protocol):
    def knows(self, name: str) -> bool: ...                        # a part or tool it can track
    def reachable(self, path: np.ndarray) -> str | None: ...      # None, or why not (no motion)
    def track(self, name: str) -> np.ndarray | None: ...          # T_base_object via markers
    def marker_offset(self, name: str) -> np.ndarray: ...         # T_x2a of the object
    def follow(self, path: np.ndarray) -> str | None: ...         # None, or the failure
    def grasp(self, name: str) -> bool: ...
    def release(self, action: str, reference: str) -> None: ...
    def use_tool(self, action: str, tool: str, part: str, reference: str) -> None: ...
    def attach_tool(self, tool: str) -> str | None: ...           # None, or why not
    def stow_tool(self) -> None: ...
    def stopped(self) -> bool: ...
    def contact(self) -> dict | None: ...   # {"engaged", "at_stop"} of the last action


@dataclass(frozen=True)
class Options:
    """Beyond the dissertation (6.4, 7.2), each switchable.

    ``closed_loop``: re-track the parts at the path's via point (where the gripper pauses above
    its goal) with three times the frames, and re-plan the rest of the path from there; judge the
    state on three times the frames too. ``contact``: use what the action felt — a part that did
    not drop in is retried at once; a bolt that no longer gives under the hammer, a screw whose
    torque rises, is at its stop — instead of waiting for the markers to tell."""

    closed_loop: bool = False
    contact: bool = False


class robot_tracking:
    """Within it, the robot tracks with ``factor`` × its usual frames (a longer look)."""

    def __init__(self, robot, factor: int):
        self.robot, self.factor = robot, factor

    def __enter__(self):
        self.saved = getattr(self.robot, "track_frames", None)
        if self.saved is not None and self.factor != 1:
            self.robot.track_frames = self.saved * self.factor

    def __exit__(self, *exc):
        if self.saved is not None:
            self.robot.track_frames = self.saved


def check_step(robot: Robot, skills: dict[str, BasicAction], action: str, tool: str | None,
               part1: str, part2: str, S) -> str | None:
    """Why a step cannot be executed, before any motion (or None): an action without a learned
    basic action, the wrong tool for it, a part or tool the robot cannot track, a state that is
    not a finite rigid transform."""
    key = f"{action}:{part1}"
    if action == "grasping" or key not in skills or (
            ACTION_FRAME.get(action) == "target" and f"grasping:{part1}" not in skills):
        return (f"no basic action {key!r} learned (known: "
                f"{', '.join(k for k in sorted(skills) if not k.startswith('grasping'))})")
    need = TOOL_OF.get(action)
    if need and f"grasping:{need}" not in skills:
        return f"no basic action 'grasping:{need}' learned: the robot cannot pick up the {need}"
    if (tool or None) != need:
        return (f"refused: {action} takes {'the ' + need if need else 'no tool'}, the script "
                f"names {tool!r}")
    for role, name in (("P1", part1), ("P2", part2), ("tool", tool)):
        if name and not robot.knows(name):
            return f"refused: the robot tracks no {role} {name!r}"
    if part1 == part2:
        return f"refused: P1 and P2 are both {part1!r}"
    S = np.asarray(S, float) if S is not None else None
    if S is None or S.shape != (4, 4) or not np.isfinite(S).all():
        return "refused: the state is not a finite 4×4 transform"
    R = S[:3, :3]
    if (np.abs(R.T @ R - np.eye(3)).max() > 1e-3 or abs(np.linalg.det(R) - 1) > 1e-3
            or np.abs(S[3] - [0, 0, 0, 1]).max() > 1e-9):
        return "refused: the state is not a rigid transform (rotation not orthonormal)"
    return None


def planned_paths(robot: Robot, skills, action, tool, part1, part2, S_goal, T_r2a, T_p2a):
    """The step's paths for the parts where they are tracked now, each checked reachable before
    any motion; a string says why the step is refused."""
    T_ref, T_part = robot.track(part2), robot.track(part1)
    if T_ref is None or T_part is None:
        return f"not tracked: {part2 if T_ref is None else part1} (before any motion)"
    paths = []
    if tool:
        T_tool = robot.track(tool)
        if T_tool is None:
            return f"not tracked: the {tool} (before any motion)"
        paths.append((f"grasping the {tool}", skills[f"grasping:{tool}"].reproduce(T_tool)))
    if ACTION_FRAME[action] == "target":
        paths.append((f"grasping the {part1}", skills[f"grasping:{part1}"].reproduce(T_part)))
        paths.append((action, skills[f"{action}:{part1}"].reproduce(
            goal_pose(T_ref @ T_r2a, S_goal, T_p2a))))
    else:
        paths.append((action, skills[f"{action}:{part1}"].reproduce(T_part)))
    for what, path in paths:
        why = robot.reachable(path)
        if why:
            return f"IK failure: {what}: {why} (refused before any motion)"
    return paths


@dataclass
class StepResult:
    index: int
    action: str
    ok: bool
    reason: str = ""
    repetitions: int = 0
    state_error_mm: float | None = None
    state_error_deg: float | None = None
    log: list[str] = field(default_factory=list)


def execute_step(robot: Robot, skills: dict[str, BasicAction], index: int, action: str,
                 tool: str | None, part1: str, part2: str, S: np.ndarray, axis_free: bool,
                 progress: Callable[[StepResult], None] | None = None,
                 options: Options = Options()) -> StepResult:
    """Σ_i = ⟨A, T, P1, P2, S⟩: grasp T (if any), apply A to P1 relative to P2 and repeat until
    the tracked state reaches S' (Eq. 6.7) within :data:`STATE_TOL_M` / :data:`STATE_TOL_DEG`.
    Every action is applied at least once (a state the registration left ambiguous about the
    part's axis — the wrench's turn — is reached by doing the action, then checked on what is
    observable). A failure says which of :data:`FAILURES`."""
    res = StepResult(index, action, False)
    key = f"{action}:{part1}"
    problem = check_step(robot, skills, action, tool, part1, part2, S)
    if problem:
        res.reason = problem
        return res
    T_r2a, T_p2a = robot.marker_offset(part2), robot.marker_offset(part1)
    S_goal = marker_state(S, T_r2a, T_p2a)
    plan = planned_paths(robot, skills, action, tool, part1, part2, S_goal, T_r2a, T_p2a)
    if isinstance(plan, str):
        res.reason = plan
        return res
    if tool:
        why = robot.attach_tool(tool)
        if why:
            res.reason = why
            return res
        res.log.append(f"holding the {tool}")

    def measured():
        Tr, Tp = robot.track(part2), robot.track(part1)
        if Tr is None or Tp is None:
            return None
        return _inv(Tr @ T_r2a) @ (Tp @ T_p2a)

    try:
        VIA = int(0.6 * STEPS)   # the demonstrations pause above the goal about here

        def go(make_path, frame0, frame_now):
            """Follow a path made for ``frame0`` (tracked before the move); closed loop: stop at
            the via point, re-track with three times the frames (``frame_now``) and re-plan the
            rest (kept as it was if the parts are not seen from there)."""
            path = make_path(frame0)
            if not options.closed_loop:
                return robot.follow(path)
            fail = robot.follow(path[:VIA])
            if fail:
                return fail
            with robot_tracking(robot, 3):
                frame = frame_now()
            return robot.follow((path if frame is None else make_path(frame))[VIA:])

        untracked = False   # the last repetition's state could not be measured
        for rep in range(MAX_REPEATS[action]):
            if robot.stopped():
                res.reason = "emergency stop"
                return res
            T_ref, T_part = robot.track(part2), robot.track(part1)
            if T_ref is None or T_part is None:
                res.reason = f"not tracked: {part2 if T_ref is None else part1}"
                return res
            if ACTION_FRAME[action] == "target":
                fail = go(skills[f"grasping:{part1}"].reproduce, T_part,
                          lambda: robot.track(part1))
                if fail:
                    res.reason = fail
                    return res
                if not robot.grasp(part1):
                    res.reason = f"missed grasp: the {part1}"
                    return res

                def goal_now():
                    Tr = robot.track(part2)
                    return None if Tr is None else goal_pose(Tr @ T_r2a, S_goal, T_p2a)

                fail = go(skills[key].reproduce, goal_pose(T_ref @ T_r2a, S_goal, T_p2a),
                          goal_now)
                if fail:
                    res.reason = fail
                    return res
                robot.release(action, part2)
            else:
                fail = go(skills[key].reproduce, T_part, lambda: robot.track(part1))
                if fail:
                    res.reason = fail
                    return res
                robot.use_tool(action, tool or "", part1, part2)
            res.repetitions = rep + 1
            felt = robot.contact() if options.contact else None
            if felt is not None and ACTION_FRAME[action] == "target" and not felt["engaged"]:
                res.log.append(f"{action} {rep + 1}: felt the part not drop in; again")
                untracked = False
                continue
            if felt is not None and felt["at_stop"] and action in ("hammering", "screwing"):
                res.ok = True      # the bolt no longer gives, the screw's torque rises
                res.log.append(f"{action} {rep + 1}: felt the part at its stop")
                if progress is not None:
                    progress(res)
                return res
            with robot_tracking(robot, 3 if options.closed_loop else 1):
                S_meas = measured()
            untracked = S_meas is None
            if untracked:
                continue
            # compared between the models' frames, where the part's symmetry axis is z
            dt, dr = state_error(T_r2a @ S_meas @ _inv(T_p2a), np.asarray(S, float), axis_free)
            res.state_error_mm, res.state_error_deg = round(dt * 1000, 2), round(dr, 2)
            res.log.append(f"{action} {rep + 1}: state off by {dt * 1000:.1f} mm, {dr:.1f}°")
            if progress is not None:
                progress(res)
            at_stop_ok = felt is not None and felt["engaged"] and ACTION_FRAME[action] == "target"
            if felt is not None and action in ("hammering", "screwing"):
                continue   # the depth is the contact's to tell (above), not the markers'
            if (dt <= STATE_TOL_M or at_stop_ok) and dr <= STATE_TOL_DEG:
                res.ok = True
                return res
        if untracked:
            res.reason = f"not tracked: {part1} or {part2} after {res.repetitions} {action}"
            return res
        res.reason = ("missed slot" if ACTION_FRAME[action] == "target" else
                      "state not reached") + f" after {res.repetitions} {action}"
        return res
    finally:
        if tool:
            robot.stow_tool()
