"""The table-lifting world of ch. 2: Baxter (both arms; the dissertation's NAO), a dummy table, a
simulated human at the table's other end, and the named points the Vicon tracks (2.3).

Frames (Fig. 2.2). W is the Vicon's world frame. Baxter's base frame is the robot's internal frame
RI (its IK works there); three markers on its torso make the rigid body of the external frame RE.
Where the base sits in W, and how RE lies against RI, the robot's software is not told: it finds
RE → RI by calibration (Eq. 2.1) and reads the table and its own torso from the Vicon.

The dummy table is light and rigid: while both ends are held its pose follows the hands (the
human's grip at one end, the mid-point of the robot's grippers at the other); before that it
rests on two stands. Motion is kinematic, as in :mod:`pad.sims.baxter`.

The human: reach demonstrations (the left wrist from an arbitrary start to the robot-end handle,
minimum-jerk with a mid-course arc and human-like variation of start, shape, speed and end
point), the touch experiment of the size bias (2.3.3), and lift-and-lower trajectories of their
end within 20 cm (Fig. 2.8).
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from pad.core.table_lift import Frame

from .baxter import NEUTRAL, BaxterWorld, pose

DT = 0.1                    # [s] one Vicon frame at 10 fps (2.3.1): the control period
#: the table in its frame T [m]: corners 1, 2 at the human's end, 3, 4 at the robot's
TABLE_HALF = (0.50, 0.30, 0.01)
CORNERS_T = np.array([[-0.50, -0.30, 0.0], [-0.50, 0.30, 0.0], [0.50, 0.30, 0.0],
                      [0.50, -0.30, 0.0]])
#: the robot-end handles (the robot faces −x_T, so its left hand takes the −y handle)
ROBOT_HANDLES_T = {"left": np.array([0.54, -0.22, 0.0]), "right": np.array([0.54, 0.22, 0.0])}
HUMAN_HANDLE_T = np.array([-0.54, 0.0, 0.0])
#: a human's wrist marker against the point the hand grips or touches, in the frame of the thing
#: approached with the hand pointing along −x (2.3.3's "dimension difference"); Baxter's wrist
#: rigid body has its origin on the gripper's control point
HUMAN_WRIST_OFFSET = np.array([0.09, 0.0, 0.03])
#: the human's left wrist while lifting at their end (facing +x_T, left hand on the +y side)
HUMAN_LIFT_WRIST_T = np.array([-0.63, 0.15, 0.03])
#: three markers on a fixed box for the size-bias touch (2.3.3), in the box frame, which is turned
#: like the table so that both are approached along −x
BOX_MARKERS = np.array([[0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [0.0, 0.2, 0.0]])
TORSO_MARKERS_RI = np.array([[0.10, 0.12, 0.30], [0.10, -0.12, 0.30], [0.12, 0.0, 0.48]])
ROBOT_IN_W = pose([-0.90, 0.05, 0.93], Rotation.from_euler("z", 4, degrees=True))
#: the table's nominal resting pose in RI: the robot-end handles 0.62 m in front of the base
TABLE_REST_RI = pose([1.16, 0.0, -0.06], Rotation.from_euler("z", 180, degrees=True))
HUMAN_AWAY_RI = np.array([2.4, 0.9, -0.1])   # [m] where the human's wrist is, stepped back
HAND_RANGE_Z = (-0.16, 0.20)   # [m] in RI: where the arms hold the table comfortably
LIFT_RANGE_M = 0.20            # the human's end moves within 20 cm (Fig. 2.8)
MARKERS = ("human_wrist_left", "robot_wrist_left", "robot_wrist_right", "robot_torso_1",
           "robot_torso_2", "robot_torso_3", "table_corner_1", "table_corner_2",
           "table_corner_3", "table_corner_4")


def table_pose(rng: np.random.Generator | None = None, shift_m: float = 0.05,
               yaw_deg: float = 10.0) -> np.ndarray:
    """The table's resting pose in RI: nominal, or moved within ±``shift_m`` (±half in height)
    and turned within ±``yaw_deg`` — a table pose the demonstrations never saw."""
    if rng is None:
        return TABLE_REST_RI.copy()
    d = rng.uniform(-shift_m, shift_m, 3) * [1, 1, 0.5]
    yaw = rng.uniform(-yaw_deg, yaw_deg)
    return pose(TABLE_REST_RI[:3, 3] + d,
                Rotation.from_euler("z", 180 + yaw, degrees=True))


def grip_orientation(table_R: np.ndarray) -> Rotation:
    """The gripper holding a robot-end handle: its approach axis along −x_T, level."""
    f = -np.asarray(table_R)[:, 0]
    yaw = np.arctan2(f[1], f[0])
    return Rotation.from_euler("z", yaw) * Rotation.from_euler("y", 90, degrees=True)


class LiftScene:
    """Baxter, the dummy table and the human's wrist; ``markers()`` is what the Vicon tracks."""

    def __init__(self, table_RI: np.ndarray | None = None):
        self.world = BaxterWorld({}, arm="left", work_table=False)
        for arm in ("right", "left"):
            self.world.select_arm(arm)
            self.world.set_q(np.array(NEUTRAL))
        self.rest_RI = TABLE_REST_RI.copy() if table_RI is None else np.asarray(table_RI, float)
        self.world.add_box("dummy table", TABLE_HALF, self.rest_RI)
        self.holding = False
        self.human_height = 0.0           # [m] the human's end above its resting height
        self.human_away()

    # --- frames ----------------------------------------------------------------------------------
    @staticmethod
    def to_W(p_RI: np.ndarray) -> np.ndarray:
        return np.asarray(p_RI, float) @ ROBOT_IN_W[:3, :3].T + ROBOT_IN_W[:3, 3]

    def rest_frame_W(self) -> Frame:
        G = ROBOT_IN_W @ self.rest_RI
        return Frame(G[:3, 3], G[:3, :3])

    def gripper_RI(self, arm: str) -> np.ndarray:
        self.world.select_arm(arm)
        return self.world.gripper_pose()[:3, 3]

    def table_frame_W(self) -> Frame:
        """At rest on its stands, or (held) following the hands."""
        rest = self.rest_frame_W()
        if not self.holding:
            return rest
        human = rest.to_world(HUMAN_HANDLE_T) + [0, 0, self.human_height]
        left, right = (self.to_W(self.gripper_RI(a)) for a in ("left", "right"))
        robot = (left + right) / 2
        x = robot - human
        x /= np.linalg.norm(x)
        y = right - left
        y -= (y @ x) * x
        y /= np.linalg.norm(y)
        return Frame((human + robot) / 2, np.stack([x, y, np.cross(x, y)], 1))

    # --- the robot -------------------------------------------------------------------------------
    def move_hand(self, arm: str, p_RI: np.ndarray, R: Rotation, tol_m: float = 1e-4):
        """Position-controlled end effector: IK to ``p_RI`` with orientation ``R`` (to within
        ``tol_m``); → IKResult. 20 restarts, not the default 6: the left arm's IK settles in a
        local minimum for some handle poses near the body that the mirrored right arm reaches
        (measured: 26 of 100 grid poses at 0.62 m with 6 restarts, none with 20)."""
        self.world.select_arm(arm)
        return self.world.ik(pose(p_RI, R), tol_m=tol_m, restarts=20)

    def human_away(self) -> None:
        """The human steps back from the table (their wrist out of the way)."""
        self.human_wrist_W = self.to_W(HUMAN_AWAY_RI)

    def wave_arm(self, rng: np.random.Generator, n: int):
        """2.3.2: the left arm through ``n`` random configurations (yields after each, the
        configuration), then back where it was."""
        self.world.select_arm("left")
        saved = self.world.q()
        for q in waving_configurations(self.world, rng, n):
            self.world.select_arm("left")
            self.world.set_q(q)
            yield q
        self.world.select_arm("left")
        self.world.set_q(saved)

    def demonstrate_reach(self, rng: np.random.Generator):
        """One reach demonstration: the table put down somewhere new, then the human's wrist
        along :func:`reach_demonstration`, one Vicon period a step (yields after each)."""
        self.place_table(table_pose(rng))
        F = self.rest_frame_W()
        for p in reach_demonstration(rng):
            self.human_wrist_W = F.to_world(p)
            yield

    def place_table(self, table_RI: np.ndarray) -> None:
        """Put the table down on its stands at ``table_RI`` (released)."""
        self.rest_RI, self.holding, self.human_height = np.asarray(table_RI, float), False, 0.0
        self.sync_table()

    def handle_RI(self, arm: str) -> np.ndarray:
        """The true robot-end handle ``arm`` grasps, at rest, in RI."""
        return self.rest_RI[:3, :3] @ ROBOT_HANDLES_T[arm] + self.rest_RI[:3, 3]

    def grasp(self) -> None:
        """Both grippers close on the handles: from now on the table follows the hands."""
        self.holding = True
        self.sync_table()

    def sync_table(self) -> None:
        F = self.table_frame_W()
        G = np.linalg.inv(ROBOT_IN_W) @ F.matrix()
        self.world.set_object_pose("dummy table", G)

    # --- what the Vicon sees ---------------------------------------------------------------------
    def markers(self) -> tuple[list[str], np.ndarray]:
        """(names, positions (N, 3) in W) of :data:`MARKERS`, true."""
        F = self.table_frame_W()
        if self.holding:
            self.human_wrist_W = F.to_world(HUMAN_LIFT_WRIST_T)
        pos = np.vstack([self.human_wrist_W,
                         self.to_W(self.gripper_RI("left")), self.to_W(self.gripper_RI("right")),
                         self.to_W(TORSO_MARKERS_RI), F.to_world(CORNERS_T)])
        return list(MARKERS), pos

    def close(self) -> None:
        self.world.close()


# --- the human -----------------------------------------------------------------------------------
def minimum_jerk(n: int) -> np.ndarray:
    """s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ at ``n`` samples (Flash & Hogan's reaching profile)."""
    tau = np.linspace(0, 1, n)
    return 10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5


def reach_demonstration(rng: np.random.Generator, dt: float = DT) -> np.ndarray:
    """The human's left wrist in the table frame T reaching the robot-end left handle from an
    arbitrary start: (n, 3) at ``dt``, 1.4–2.6 s long. The start hangs by the side or is raised
    in front, the path arcs over the table's edge, and the end varies by a few millimetres."""
    goal = ROBOT_HANDLES_T["left"] + HUMAN_WRIST_OFFSET + rng.normal(0, 0.002, 3)
    start = goal + [rng.uniform(0.25, 0.45), rng.uniform(-0.25, 0.10), rng.uniform(-0.45, -0.10)]
    n = max(int(round(rng.uniform(1.4, 2.6) / dt)), 8)
    s = minimum_jerk(n)[:, None]
    arc = np.sin(np.pi * minimum_jerk(n))[:, None] * [rng.uniform(-0.05, 0.05),
                                                      rng.uniform(-0.06, 0.06),
                                                      rng.uniform(0.05, 0.15)]
    tremor = rng.normal(0, 0.001, (n, 3)) * (1 - s)
    return start + (goal - start) * s + arc + tremor


def touch_offsets(rng: np.random.Generator, n: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """2.3.3's size-bias experiment, as truth: the human's and the robot's wrist markers when each
    touches the same point of a fixed box, in the box's frame (approach along −x), n times each
    (a person's touch varies by a few millimetres, the robot's by its IK)."""
    human = HUMAN_WRIST_OFFSET + rng.normal(0, 0.002, (n, 3))
    robot = np.zeros((n, 3)) + rng.normal(0, 0.0002, (n, 3))
    return human, robot


#: the fixed box of the touch experiment, in W (turned like the resting table)
BOX_IN_W = pose([-0.25, 0.55, 0.83], Rotation.from_euler("z", 184, degrees=True))
TOUCH_POINT_BOX = np.array([0.0, 0.1, 0.05])


def touch_points(rng: np.random.Generator, n: int = 5) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """The touch experiment's truth in W: (who, the box's three markers (3, 3), the wrist (3,))
    for the human's and then the robot's ``n`` touches of the same point."""
    human, robot = touch_offsets(rng, n)
    box = BOX_MARKERS @ BOX_IN_W[:3, :3].T + BOX_IN_W[:3, 3]
    return [(who, box, BOX_IN_W[:3, :3] @ (TOUCH_POINT_BOX + off) + BOX_IN_W[:3, 3])
            for who, offsets in (("human", human), ("robot", robot)) for off in offsets]


def lift_trajectory(rng: np.random.Generator, duration_s: float = 20.0, dt: float = DT
                    ) -> np.ndarray:
    """The human's end above its resting height [m], one value per ``dt``: holds, then lifts or
    lowers to a new height within [0, 0.20] m at 0.06–0.20 m/s (minimum jerk), again and again
    (Fig. 2.8)."""
    n = int(round(duration_s / dt))
    out, h = [], 0.0
    while len(out) < n:
        out.extend([h] * max(1, int(round(rng.uniform(0.3, 1.5) / dt))))
        goal = rng.uniform(0.0, LIFT_RANGE_M) if h < 0.1 else rng.uniform(0.0, 0.5 * h)
        if abs(goal - h) < 0.03:
            goal = LIFT_RANGE_M if h < 0.1 else 0.0
        steps = max(2, int(round(abs(goal - h) / rng.uniform(0.06, 0.20) / dt)))
        out.extend(h + (goal - h) * minimum_jerk(steps + 1)[1:])
        h = goal
    return np.asarray(out[:n])


def waving_configurations(world: BaxterWorld, rng: np.random.Generator, n: int = 40
                          ) -> np.ndarray:
    """Random joint configurations of the selected arm for calibration (2.3.2: "the robot waves
    its hand in random trajectories trying to cover all the possible joint configurations"),
    drawn in the middle 60 % of each joint's range."""
    mid, half = (world.lower + world.upper) / 2, (world.upper - world.lower) / 2
    return mid + rng.uniform(-0.6, 0.6, (n, len(mid))) * half

