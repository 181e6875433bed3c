"""The simulated Baxter executing skill scripts (ch. 6): the imperative shell around
:mod:`pad.core.execution`.

- :func:`learn_skills`: the basic actions learned by scaffolding (GMM/GMR of 40-step
  demonstrations, :mod:`pad.sims.robot_tasks`).
- :func:`calibrate`: the Xtion's pose in the base frame from a marker pattern held by the gripper
  at 10 poses — seen by the Xtion (with the tracker's noise) and known in the base frame through
  the forward kinematics — by the SVD alignment of 6.1.3 (:func:`pad.core.calibration.
  rigid_align`), so G_XB carries a calibration error, as on the real robot.
- :class:`SimRobot`: the :class:`~pad.core.execution.Robot` of the core — parts tracked through
  the simulated AR markers (1 cm / 5° per frame, a second of frames averaged), never through the world's
  truth; paths followed by IK; grasps, drops and tool effects with the tolerances of
  :mod:`pad.sims.robot_tasks`.
- :func:`run_script`: a world laid out for a script's start, then every step executed.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from pad.core import calibration as C
from pad.core.execution import ACTION_FRAME, BasicAction, Options, StepResult, execute_step
from pad.sims import catalog, robot_tasks as RT
from pad.sims.baxter import TABLE_CENTER, TABLE_TOP_Z, BaxterWorld
from pad.sims.markers import MarkerModel, marker_layout

OBJECTS = ("red board", "bolt", "nut", "screw", "hammer", "screwdriver", "wrench")
SKILLS = (("grasping", "bolt"), ("grasping", "nut"), ("grasping", "screw"),
          ("grasping", "hammer"), ("grasping", "screwdriver"), ("grasping", "wrench"),
          ("inserting", "bolt"), ("inserting", "screw"), ("aligning", "nut"),
          ("hammering", "bolt"), ("wrenching", "bolt"), ("screwing", "screw"))
TRACK_FRAMES = 25   # one second of the 25 Hz tracker, the robot standing still


def learn_skills(seed: int = 0, demos: int = 8) -> dict[str, BasicAction]:
    """Every basic action the six-step task needs, from ``demos`` scaffolding demonstrations."""
    out = {}
    for k, (action, obj) in enumerate(SKILLS):
        rng = np.random.default_rng([seed, 61, k])
        ds = RT.demonstrations(action, obj, demos, rng)
        R_nom = RT.action_goal(action, obj)[:3, :3]
        out[f"{action}:{obj}"] = BasicAction.learn(action, ds, R_nom, seed)
    return out


def xtion_in_base() -> np.ndarray:
    """The Xtion across the table from Baxter, looking down at the work area at about 45°."""
    eye = np.array([TABLE_CENTER[0] + 0.75, TABLE_CENTER[1], TABLE_TOP_Z + 0.65])
    target = np.array([TABLE_CENTER[0] - 0.05, TABLE_CENTER[1], TABLE_TOP_Z])
    z = (target - eye) / np.linalg.norm(target - eye)
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    return C.homogeneous(np.stack([x, np.cross(z, x), z], 1), eye)


def layout(rng: np.random.Generator, jitter: float = 1.0) -> dict[str, np.ndarray]:
    """The table at the start of a run: the board in the work area, the loose parts and the tools
    beside it, each shifted up to 2 cm and turned up to 15° (× ``jitter``)."""
    cx, cy = TABLE_CENTER[0] - 0.12, TABLE_CENTER[1]
    spots = {"red board": (cx, cy), "bolt": (cx - 0.06, cy + 0.14), "nut": (cx + 0.02, cy + 0.16),
             "screw": (cx + 0.10, cy + 0.14), "hammer": (cx + 0.05, cy - 0.20),
             "screwdriver": (cx + 0.05, cy - 0.28), "wrench": (cx + 0.05, cy - 0.12)}
    out = {}
    for n, (x, y) in spots.items():
        d = rng.uniform(-0.02, 0.02, 2) * jitter
        yaw = np.deg2rad(rng.uniform(-15, 15) * jitter)
        out[n] = RT.T([x + d[0], y + d[1], TABLE_TOP_Z], Rotation.from_euler("z", yaw).as_matrix())
    return out


@dataclass
class Calibration:
    G_BX: np.ndarray        # the Xtion's pose in the base frame, as estimated
    rms_m: float
    error_m: float          # at the work area: |estimated − true| of a point on the table
    error_deg: float


def calibrate(world: BaxterWorld, T_base_xtion: np.ndarray, markers: MarkerModel,
              rng: np.random.Generator, poses: int = 10, frames: int = 25) -> Calibration:
    """6.1.2 / 6.1.3: a marker pattern on the gripper, shown to the Xtion at ``poses`` gripper
    poses over the work area; each seen for ``frames`` frames (averaged); its positions in the
    Xtion frame against the same points in the base frame (forward kinematics) give G_BX by the
    SVD alignment."""
    pts_x, pts_b = [], []
    q0 = world.q()
    T_cb = np.linalg.inv(T_base_xtion)
    for _ in range(poses):
        p = [rng.uniform(0.5, 0.8), rng.uniform(-0.05, 0.35), TABLE_TOP_Z + rng.uniform(0.1, 0.3)]
        r = world.ik(RT.T(p, RT.R_DOWN))
        if not r.ok:
            continue
        G = world.gripper_pose()
        pattern = G @ RT.T([0.0, 0.0, -0.03])          # the pattern on the gripper's back
        for _ in range(frames):
            pc = T_cb @ pattern
            pts_x.append(pc[:3, 3] + rng.normal(0, markers.pos_sigma, 3))
            pts_b.append(pattern[:3, 3])
    world.set_q(q0)
    G_BX, rms = C.rigid_align(np.array(pts_x), np.array(pts_b))
    probe = np.array([TABLE_CENTER[0] - 0.12, TABLE_CENTER[1], TABLE_TOP_Z])
    x = C.apply(np.linalg.inv(T_base_xtion), probe[None])
    err = float(np.linalg.norm(C.apply(G_BX, x)[0] - probe))
    dR = Rotation.from_matrix(G_BX[:3, :3].T @ T_base_xtion[:3, :3]).magnitude()
    return Calibration(G_BX, rms, err, float(np.degrees(dR)))


class SimRobot:
    """The :class:`pad.core.execution.Robot` on the simulated Baxter."""

    def __init__(self, world: BaxterWorld, skills: dict[str, BasicAction], calib: Calibration,
                 T_base_xtion: np.ndarray, rng: np.random.Generator,
                 markers: MarkerModel | None = None):
        self.world, self.skills, self.calib, self.rng = world, skills, calib, rng
        self.T_bx = T_base_xtion
        self.markers = markers or MarkerModel()
        self.layout = marker_layout(OBJECTS)
        self.homes = world.object_poses()
        self.held: tuple[str, np.ndarray] | None = None
        self.tool: tuple[str, np.ndarray] | None = None
        self.estop = False
        self.stop_event = None      # a threading.Event set from outside (the e-stop key)
        self.on_path = None         # called after each path followed
        self.paths: list[np.ndarray] = []
        self.motion_s = 0.0         # [s] the real duration of the motions followed
        self.felt: dict | None = None   # the last action's contact, for the contact checks
        self.track_frames = TRACK_FRAMES
        #: where marker frames come from: None — the marker model in this process; else
        #: ``source(names, pos, quat, hand, n) → [(ids, pos, quat), …]`` (the executor actor's:
        #: through the robot Xtion's ``markers`` actor on the bus)
        self.marker_source = None

    # --- sensing -------------------------------------------------------------------------------
    def marker_offset(self, name: str) -> np.ndarray:
        return next(m.T_obj_marker for m in self.layout if m.obj == name)

    def track(self, name: str) -> np.ndarray | None:
        """The object's pose from :data:`TRACK_FRAMES` frames of its markers (from
        :attr:`marker_source`), through the calibrated G_BX; None when no marker of it was
        seen."""
        poses = self.world.object_poses()
        names = list(poses)
        pos = np.array([poses[n][:3, 3] for n in names])
        quat = np.array([Rotation.from_matrix(poses[n][:3, :3]).as_quat() for n in names])
        hand = self.world.gripper_pose()[:3, 3][None]
        mine = [m for m in self.layout if m.obj == name]
        offs = {m.id: m.T_obj_marker for m in mine}
        if self.marker_source is None:
            frames = [self.markers.observe(mine, names, pos, quat, hand, self.T_bx, self.rng)
                      for _ in range(self.track_frames)]
        else:
            frames = self.marker_source(names, pos, quat, hand, self.track_frames)
        ps, Rs = [], []
        for ids, p, q in frames:
            for i, pi, qi in zip(ids, p, q):
                if int(i) not in offs:
                    continue
                T_cm = RT.T(pi, Rotation.from_quat(qi).as_matrix())
                T_bo = self.calib.G_BX @ T_cm @ np.linalg.inv(offs[int(i)])
                ps.append(T_bo[:3, 3])
                Rs.append(T_bo[:3, :3])
        if not ps:
            return None
        return RT.T(np.mean(ps, 0), Rotation.from_matrix(np.array(Rs)).mean().as_matrix())

    def knows(self, name: str) -> bool:
        return name in self.world.bodies and any(m.obj == name for m in self.layout)

    def reachable(self, path: np.ndarray, stride: int = 4) -> str | None:
        """Every ``stride``-th point of ``path`` and its last, solved by IK from the current
        configuration, the arm put back: None, or the first unreachable point. (A GMR path is
        smooth: between reachable points 4 steps apart it does not leave the workspace.)"""
        q0 = self.world.q()
        idx = sorted(set(range(0, len(path), stride)) | {len(path) - 1})
        try:
            for k in idx:
                G = path[k]
                r = self.world.ik(G)
                if not r.ok:
                    return (f"point {k + 1}/{len(path)} unreachable ({r.pos_error_m * 1000:.1f} "
                            f"mm, {r.rot_error_deg:.1f}° off)")
            return None
        finally:
            self.world.set_q(q0)

    # --- acting --------------------------------------------------------------------------------
    def follow(self, path: np.ndarray) -> str | None:
        self.paths.append(path)
        for k, G in enumerate(path):
            if self.stopped():
                return "emergency stop"
            r = self.world.ik(G)
            if not r.ok:
                return (f"IK failure at point {k + 1}/{len(path)}: {r.pos_error_m * 1000:.1f} mm, "
                        f"{r.rot_error_deg:.1f}° from the path")
            self._carry()
            self.motion_s += RT.PATH_POINT_S
        if self.on_path is not None:
            self.on_path()
        return None

    def _carry(self) -> None:
        G = self.world.gripper_pose()
        for held in (self.held, self.tool):
            if held is not None:
                self.world.set_object_pose(held[0], G @ held[1])

    def grasp(self, name: str) -> bool:
        G, T_obj = self.world.gripper_pose(), self.world.object_pose(name)
        if not RT.grasp_caught(G, T_obj, name):
            return False
        self.held = (name, np.linalg.inv(G) @ T_obj)
        return True

    def release(self, action: str, reference: str) -> None:
        if self.held is None:
            return
        name, _ = self.held
        T_new, seated = RT.seat_or_drop(name, action, self.world.object_pose(name),
                                        self.world.object_pose(reference), reference, TABLE_TOP_Z)
        self.world.set_object_pose(name, T_new)
        self.felt = {"engaged": seated, "at_stop": seated}
        self.held = None
        self._lift()

    def attach_tool(self, tool: str) -> str | None:
        """Pick the tool up and fix it to the gripper: None, or why not."""
        T_tool = self.track(tool)
        if T_tool is None:
            return f"not tracked: the {tool}"
        fail = self.follow(self.skills[f"grasping:{tool}"].reproduce(T_tool))
        if fail is not None:
            return fail
        G = self.world.gripper_pose()
        if not RT.grasp_caught(G, self.world.object_pose(tool), tool):
            return f"missed grasp: the {tool}"
        self.tool = (tool, np.linalg.inv(G) @ self.world.object_pose(tool))
        self._lift()
        return None

    def use_tool(self, action: str, tool: str, part: str, reference: str) -> None:
        G = self.world.gripper_pose()
        tip = G[:3, 3] + G[:3, 2] * RT.TOOL_TIP_M[tool]
        T_new, engaged, at_stop = RT.tool_effect(action, tip, self.world.object_pose(part),
                                                 self.world.object_pose(reference), part,
                                                 reference)
        self.world.set_object_pose(part, T_new)
        self.felt = {"engaged": engaged, "at_stop": at_stop}
        self._lift()

    def stow_tool(self) -> None:
        if self.tool is not None:
            self.world.set_object_pose(self.tool[0], self.homes[self.tool[0]])
            self.tool = None

    def _lift(self, dz: float = 0.08) -> None:
        G = self.world.gripper_pose()
        G[2, 3] += dz
        self.world.ik(G)
        self._carry()

    def contact(self) -> dict | None:
        """What the last action felt (the simulator's contact): the tool engaged / the part
        dropped in, and whether the part was already at its stop."""
        return self.felt

    def stopped(self) -> bool:
        if self.stop_event is not None and self.stop_event.is_set():
            self.estop = True
        return self.estop


def start_state(steps_done: list[tuple[str, str]], objects: dict[str, np.ndarray],
                reference: str = "red board") -> dict[str, np.ndarray]:
    """The table after the steps already done (action, part) — the parts seated and driven as
    Table 5.4 has them — for a script that starts in the middle of the task."""
    out = dict(objects)
    T_ref = out[reference]
    for action, part in steps_done:
        if action in ("inserting", "aligning"):
            out[part] = T_ref @ RT.seated_pose(part, action, reference)
        elif action == "hammering":
            local = np.linalg.inv(T_ref) @ out[part]
            local[2, 3] = catalog.get(reference).size[2]
            out[part] = T_ref @ local
        elif action == "screwing":
            local = np.linalg.inv(T_ref) @ out[part]
            local[2, 3] = catalog.get(reference).size[2] + 0.005
            out[part] = T_ref @ local
        elif action == "wrenching":
            out[part] = out[part] @ RT.T([0, 0, 0], Rotation.from_euler(
                "z", RT.WRENCH_TURN_DEG, degrees=True).as_matrix())
    return out


def run_script(script, skills: dict[str, BasicAction], seed: int, steps_done=(),
               markers: MarkerModel | None = None, options=None) -> dict:
    """Lay the table out (seeded), calibrate, execute every step of ``script`` (a
    :class:`pad.core.script.SkillScript`); returns each step's result and the calibration."""
    rng = np.random.default_rng([seed, 67])
    objects = start_state(list(steps_done), layout(rng))
    T_bx = xtion_in_base()
    markers = markers or MarkerModel()
    with BaxterWorld(objects) as world:
        cal = calibrate(world, T_bx, markers, rng)
        robot = SimRobot(world, skills, cal, T_bx, rng, markers)
        results: list[StepResult] = []
        options = options or Options()
        t0 = time.perf_counter()
        for st in script.steps:
            if st.T is None:
                results.append(StepResult(st.index, st.action, False,
                                          f"no state in the script ({st.reason})"))
                break
            axis_free = bool(st.ambiguous)
            r = execute_step(robot, skills, st.index, st.action, st.tool or None, st.part1,
                             st.part2, st.T, axis_free, options=options)
            results.append(r)
            if not r.ok:
                break
        return {"steps": results, "calibration": cal, "final": world.object_poses(),
                "paths": robot.paths, "motion_s": robot.motion_s,
                "execution_wall_s": time.perf_counter() - t0}


def classify(reason: str) -> str:
    """The failure class of a step's reason (Table 6.1's failure column)."""
    for c in ("missed grasp", "missed slot", "state not reached", "IK failure", "not tracked",
              "emergency stop", "no basic action", "no state in the script", "refused"):
        if reason.startswith(c):
            return c
    return "other"


def needed_actions() -> tuple[str, ...]:
    return tuple(a for a in ACTION_FRAME if a != "grasping")
