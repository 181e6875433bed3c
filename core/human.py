"""Kinematic model of a human upper body: forward kinematics, joint limits, IK, and the torso's
bend over a table for what lies beyond the standing arm (:meth:`HumanModel.lean_to_reach`).

Body frame B: origin on the floor between the feet, x forward, y to the subject's left, z up [m].
Each arm has 8 joints (all [rad]):

    0 shoulder flexion   (raise forward)        4 elbow pronation (forearm twist)
    1 shoulder abduction (raise sideways)       5 wrist flexion   (pitch)
    2 shoulder rotation  (about the upper arm)  6 wrist deviation (yaw)
    3 elbow flexion                             7 wrist roll

At zero the arm hangs down with the palm facing the body; the left arm is the mirror image of the
right (rotations about x and z change sign). The hand frame's -z axis points from the wrist along
the fingers; the Kinect "hand" joint is the palm centre, half a hand length from the wrist.

The index finger and thumb have roll, pitch and yaw each (what the Vicon glove of dissertation
4.2.1 measures); they move the fingertips but nothing else, so they are not part of the arm chain.

IK is damped least squares on a numerical Jacobian, batched through one vectorised FK call per
iteration, with the subject's preferred posture pulled in through the null space. No library does
IK for a custom 8-joint human chain with posture bias and limits (pybullet would need a URDF
and gives no null-space control), hence the hand-written solver.

References
----------
C. W. Wampler, "Manipulator inverse kinematic solutions based on vector formulations and damped
least-squares methods", IEEE Trans. SMC 16(1), 1986.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .anthropometry import Segments, Subject, segments

N_ARM = 8
ARM_JOINTS = ("shoulder_flexion", "shoulder_abduction", "shoulder_rotation", "elbow_flexion",
              "elbow_pronation", "wrist_flexion", "wrist_deviation", "wrist_roll")
#: joint limits [rad], shape (8, 2), the same for both arms in the mirrored convention. Shoulder
#: abduction goes to -90° because, with the arm flexed forward, it is horizontal adduction (reaching
#: across the body); the model has no collision with the torso.
ARM_LIMITS = np.deg2rad(np.array([
    [-50, 180], [-90, 150], [-90, 90], [0, 150], [-90, 90], [-70, 70], [-25, 35], [-30, 30],
], dtype=float))
FINGER_JOINTS = ("index_roll", "index_pitch", "index_yaw", "thumb_roll", "thumb_pitch", "thumb_yaw")
FINGER_LIMITS = np.deg2rad(np.array([
    [-15, 15], [0, 100], [-20, 20], [-30, 30], [0, 80], [-40, 40],
], dtype=float))

ORIENT_WEIGHT = 0.1   # [m/rad]: 1 rad of hand orientation error weighs like 10 cm of position
#: the torso bends further forward when a target lies beyond this share of the straight arm's
#: reach (:meth:`HumanModel.lean_to_reach`) ...
REACH_FRACTION = 0.95
#: [rad] ... by at most this much (35°) beyond the subject's own lean ...
MAX_EXTRA_LEAN = np.deg2rad(35.0)
#: [s] ... held this long on each side of the need, and eased in and out over 4/3 as long again
#: (:func:`anticipated_lean`)
LEAN_LEAD_S = 0.4


# Elementary rotations, batched over the shape of ``a``. Filled in place: with np.stack of nested
# lists, stack() was the IK's top entry in cProfile, and rendering the six-step task took about
# 4x longer (pad bench sim measures the present speed).
def _rx(a):
    a = np.asarray(a, float)
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    R[..., 0, 0] = 1.0
    R[..., 1, 1], R[..., 1, 2], R[..., 2, 1], R[..., 2, 2] = c, -s, s, c
    return R


def _ry(a):
    a = np.asarray(a, float)
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    R[..., 1, 1] = 1.0
    R[..., 0, 0], R[..., 0, 2], R[..., 2, 0], R[..., 2, 2] = c, s, -s, c
    return R


def _rz(a):
    a = np.asarray(a, float)
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    R[..., 2, 2] = 1.0
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1] = c, -s, s, c
    return R


#: each arm joint's axis (0 x, 1 y, 2 z) and the sign of its angle for the right arm (the left
#: arm mirrors the x and z rotations): shoulder y, x, z; elbow y, z; wrist y, x, z
_ARM_AXES = np.array([1, 0, 2, 1, 2, 1, 0, 2])
_ARM_SIGN = np.array([-1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0, 1.0])
_PLANE = np.array([(1, 2), (2, 0), (0, 1)])[_ARM_AXES]    # the plane each rotation turns (i, k)
_J = np.arange(8)
_AT_ONE = 4 * _ARM_AXES                                    # flat (3 x 3) index of R[axis, axis]
_J2 = np.r_[_J, _J]
_AT_C = np.r_[4 * _PLANE[:, 0], 4 * _PLANE[:, 1]]          # R[i, i], R[k, k]
_AT_MINUS_S = 3 * _PLANE[:, 0] + _PLANE[:, 1]              # R[i, k]
_AT_S = 3 * _PLANE[:, 1] + _PLANE[:, 0]                    # R[k, i]


def _arm_rotations(q: np.ndarray, side: int) -> np.ndarray:
    """The eight elementary rotations of :meth:`HumanModel.arm_fk`, (..., 8, 3, 3), in one pass
    (eight _rx/_ry/_rz calls were half of FK's cost in the IK loop; the same numbers)."""
    a = q * (_ARM_SIGN * np.where(_ARM_AXES == 1, 1.0, float(side)))
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (9,))
    R[..., _J, _AT_ONE] = 1.0
    R[..., _J2, _AT_C] = np.concatenate([c, c], axis=-1)
    R[..., _J, _AT_MINUS_S] = -s
    R[..., _J, _AT_S] = s
    return R.reshape(a.shape + (3, 3))


def rotvec_of(R: np.ndarray) -> np.ndarray:
    """Rotation vectors [rad] of rotation matrices, shape (..., 3, 3) → (..., 3)."""
    from scipy.spatial.transform import Rotation

    shape = R.shape[:-2]
    return Rotation.from_matrix(R.reshape(-1, 3, 3)).as_rotvec().reshape(*shape, 3)


@dataclass(frozen=True)
class ArmPose:
    """FK result for a batch of arm configurations (all in body frame B)."""

    shoulder: np.ndarray   # (..., 3) [m]
    elbow: np.ndarray      # (..., 3) [m]
    wrist: np.ndarray      # (..., 3) [m]
    palm: np.ndarray       # (..., 3) [m]
    R_hand: np.ndarray     # (..., 3, 3) hand orientation in B


class HumanModel:
    """One subject's kinematics: FK of both arms and the body's fixed joints, and arm IK."""

    def __init__(self, subject: Subject):
        self.subject = subject
        self.seg: Segments = segments(subject)
        # tall subjects lean further over the same table
        self.lean = subject.style.lean + 0.5 * max(0.0, subject.height_m - 1.70)   # [rad]
        self.R_torso = _ry(np.array(self.lean))         # torso leans forward about the hips
        self.hip_center = np.array([0.0, 0.0, self.seg.hip_height])
        up = self.seg.shoulder_height - self.seg.hip_height
        self._up = np.array([0.0, 0.0, up])
        self.shoulder_center = self.hip_center + self.R_torso @ self._up
        s = self.seg.shoulder_half_width
        self._shoulder_offset = {side: np.array([0.0, -side * s, up]) for side in (1, -1)}
        self.shoulders = {side: self.hip_center + self.R_torso @ self._shoulder_offset[side]
                          for side in (1, -1)}          # 1 = right, -1 = left
        #: [m] shoulder to palm with the arm straight
        self.arm_reach = self.seg.upper_arm + self.seg.forearm + 0.5 * self.seg.hand
        st = subject.style
        self.rest = np.array([0.25, st.elbow_out, 0.0, 1.2, 0.0, 0.0, 0.0, 0.0])

    # --- forward kinematics --------------------------------------------------------------------
    def torso(self, lean: np.ndarray | float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The torso's rotation (..., 3, 3) and the shoulder centre (..., 3) [m, B] when it
        leans ``lean`` [rad] (shape (...)) further forward than the subject's own lean, about
        the hips; None: the subject's own."""
        if lean is None:
            return self.R_torso, self.shoulder_center
        R = _ry(self.lean + np.asarray(lean, float))
        return R, self.hip_center + R @ self._up

    def shoulder(self, side: int, lean: np.ndarray | float) -> np.ndarray:
        """(..., 3) [m, B] the ``side`` arm's shoulder when the torso leans ``lean`` [rad]
        (shape (...)) further forward than the subject's own lean, about the hips."""
        R = _ry(self.lean + np.asarray(lean, float))
        return self.hip_center + R @ self._shoulder_offset[side]

    def arm_fk(self, q: np.ndarray, side: int = 1, lean: np.ndarray | float | None = None
               ) -> ArmPose:
        """FK of the right (``side=1``) or left (``-1``) arm; ``q`` shape (..., 8) [rad].
        ``lean`` [rad], broadcast against ``q``'s leading shape: the torso's lean beyond the
        subject's own (bending over the table to reach further, :meth:`lean_to_reach`)."""
        q = np.asarray(q, dtype=float)
        seg = self.seg
        r = _arm_rotations(q, side)   # the eight joints' elementary rotations, (..., 8, 3, 3)
        R_t, _ = self.torso(lean)
        R_sh = R_t @ r[..., 0, :, :] @ r[..., 1, :, :] @ r[..., 2, :, :]
        R_el = R_sh @ r[..., 3, :, :] @ r[..., 4, :, :]
        R_hand = R_el @ r[..., 5, :, :] @ r[..., 6, :, :] @ r[..., 7, :, :]
        sh = np.broadcast_to(self.shoulders[side] if lean is None else self.shoulder(side, lean),
                             q.shape[:-1] + (3,))
        elbow = sh - seg.upper_arm * R_sh[..., :, 2]
        wrist = elbow - seg.forearm * R_el[..., :, 2]
        palm = wrist - 0.5 * seg.hand * R_hand[..., :, 2]
        return ArmPose(sh, elbow, wrist, palm, R_hand)

    def fingertips(self, pose: ArmPose, fingers: np.ndarray, side: int = 1) -> np.ndarray:
        """Index and thumb tip positions (..., 2, 3) for finger angles (..., 6) [rad]."""
        f = np.asarray(fingers, dtype=float)
        L = self.seg.hand
        base_i = pose.palm - 0.3 * L * pose.R_hand[..., :, 2] + 0.02 * L * pose.R_hand[..., :, 0]
        base_t = pose.wrist - 0.25 * L * pose.R_hand[..., :, 2] + 0.25 * L * pose.R_hand[..., :, 0]
        R_i = pose.R_hand @ _rx(side * f[..., 0]) @ _ry(-f[..., 1]) @ _rz(side * f[..., 2])
        R_t = pose.R_hand @ _rz(side * f[..., 3]) @ _ry(-f[..., 4]) @ _rx(side * f[..., 5])
        tip_i = base_i - 0.45 * L * R_i[..., :, 2]
        tip_t = base_t - 0.35 * L * R_t[..., :, 2]
        return np.stack([tip_i, tip_t], axis=-2)

    def kinect_joints(self, q_right: np.ndarray, q_left: np.ndarray,
                      lean: np.ndarray | None = None) -> np.ndarray:
        """The 20 Kinect v1 joints (..., 20, 3) in body frame B, standing, for both arms' angles
        and the torso's ``lean`` (..., ) [rad] beyond the subject's own (None: none)."""
        r, l = self.arm_fk(q_right, 1, lean), self.arm_fk(q_left, -1, lean)
        shape = r.palm.shape[:-1]
        seg = self.seg
        out = np.empty(shape + (20, 3))
        hip = self.hip_center
        R_t, sc = self.torso(lean)

        def put(i, p):
            out[..., i, :] = p

        put(0, hip)
        put(1, hip + 0.45 * (sc - hip))
        put(2, sc)
        put(3, sc + R_t @ np.array([0, 0, seg.head_height - seg.shoulder_height]))
        for base, arm in ((4, l), (8, r)):
            put(base, arm.shoulder)
            put(base + 1, arm.elbow)
            put(base + 2, arm.wrist)
            put(base + 3, arm.palm)
        for base, side in ((12, -1), (16, 1)):
            y = -side * seg.hip_half_width
            put(base, [0, y, seg.hip_height])
            put(base + 1, [0.02, y, seg.knee_height])
            put(base + 2, [0, y, seg.ankle_height])
            put(base + 3, [0.6 * seg.foot, y, 0.0])
        return out

    # --- inverse kinematics --------------------------------------------------------------------
    def arm_ik(self, palm: np.ndarray, R_hand: np.ndarray | None, q0: np.ndarray, side: int = 1,
               *, tol: float = 1e-4, max_iter: int = 100, damping: float = 0.01,
               posture_gain: float = 0.05, lean: float | None = None
               ) -> tuple[np.ndarray, float]:
        """Joint angles putting the palm at ``palm`` [m, B], then the hand at ``R_hand``, with
        the torso leaning ``lean`` [rad] beyond the subject's own (None: none).

        Task-priority damped least squares: the palm position is the primary task; the hand
        orientation is pursued in the position task's null space (it yields where the arm cannot
        do both), and the subject's preferred posture in what is left. Starts from ``q0`` (the
        previous frame's solution keeps trajectories continuous), respects :data:`ARM_LIMITS`,
        and stops when the palm is within ``tol`` [m] and the step has become negligible.
        Returns (q, palm position error [m]).
        """
        lo, hi = ARM_LIMITS[:, 0], ARM_LIMITS[:, 1]
        q = np.clip(np.asarray(q0, float), lo, hi)
        eps = 1e-6
        eye = eps * np.eye(N_ARM)
        I = np.eye(N_ARM)
        damp_p, damp_o = damping ** 2 * np.eye(3), (3 * damping) ** 2 * np.eye(3)
        qs = np.empty((N_ARM + 1, N_ARM))   # q, then q with each joint nudged by eps
        err = np.inf
        for _ in range(max_iter):
            qs[0] = q
            np.add(q, eye, out=qs[1:])
            pose = self.arm_fk(qs, side, lean)
            E = self._errors(pose, palm, R_hand)        # (9, 3|6): unperturbed, then each joint
            e = E[0]
            err = float(np.sqrt(e[:3] @ e[:3]))
            J = (E[0] - E[1:]).T / eps                  # d(residual)/dq, shape (3|6, 8)
            Jp = J[:3]
            Jp_pinv = np.linalg.solve(Jp @ Jp.T + damp_p, Jp).T
            dq = Jp_pinv @ e[:3]
            N = I - Jp_pinv @ Jp
            if R_hand is not None:
                Jo = J[3:] @ N
                Jo_pinv = np.linalg.solve(Jo @ Jo.T + damp_o, Jo).T
                dq = dq + Jo_pinv @ (e[3:] - J[3:] @ dq)
                N = N - Jo_pinv @ Jo
            dq = dq + N @ (posture_gain * (self.rest - q))
            step = np.sqrt(dq @ dq)
            if step > 0.5:
                dq *= 0.5 / step
            q = np.clip(q + dq, lo, hi)
            if err < tol and step < 1e-3:
                break
        pose = self.arm_fk(q, side, lean)
        return q, float(np.linalg.norm(pose.palm - palm))

    @staticmethod
    def _errors(pose: ArmPose, palm, R_hand) -> np.ndarray:
        """Weighted residuals [m] of a batch of poses against the target: (B, 3) or (B, 6)."""
        if R_hand is None:
            return palm - pose.palm
        out = np.empty(pose.palm.shape[:-1] + (6,))
        np.subtract(palm, pose.palm, out=out[:, :3])
        R_err = R_hand @ np.swapaxes(pose.R_hand, -1, -2)
        # log map of R_err, vectorised and safe at small angles
        cos = np.clip((np.trace(R_err, axis1=-2, axis2=-1) - 1) / 2, -1.0, 1.0)
        ang = np.arccos(cos)
        v = out[:, 3:]   # filled in place, then scaled: the rotation vector's axis part
        np.subtract(R_err[:, 2, 1], R_err[:, 1, 2], out=v[:, 0])
        np.subtract(R_err[:, 0, 2], R_err[:, 2, 0], out=v[:, 1])
        np.subtract(R_err[:, 1, 0], R_err[:, 0, 1], out=v[:, 2])
        sin = np.sin(ang)
        scale = np.where(ang < 1e-6, 0.5, ang / (2 * np.where(sin == 0, 1.0, sin)))
        v[...] = ORIENT_WEIGHT * v * scale[:, None]
        return out

    def solve_trajectory(self, palms: np.ndarray, R_hands: np.ndarray | None, side: int = 1,
                         q0: np.ndarray | None = None, lean: np.ndarray | None = None
                         ) -> tuple[np.ndarray, np.ndarray]:
        """IK along a trajectory: (q (T, 8), palm error (T,) [m]), with the torso leaning
        ``lean`` (T,) [rad] beyond the subject's own at each frame (None: none).

        Each frame starts from the last solution extrapolated by its velocity, so a smooth path
        needs two or three iterations a frame.
        """
        q = self.rest.copy() if q0 is None else np.asarray(q0, float)
        q_prev = q
        qs, res = np.empty((len(palms), N_ARM)), np.empty(len(palms))
        for t in range(len(palms)):
            guess = q + 0.8 * (q - q_prev)
            q_prev = q
            q, res[t] = self.arm_ik(palms[t], None if R_hands is None else R_hands[t], guess, side,
                                    max_iter=30, lean=None if lean is None else float(lean[t]))
            qs[t] = q
        return qs, res

    # --- bending over the table ----------------------------------------------------------------
    def lean_to_reach(self, palms: np.ndarray, side: int = 1, *,
                      fraction: float = REACH_FRACTION, max_lean: float = MAX_EXTRA_LEAN
                      ) -> np.ndarray:
        """(T,) [rad] how much further than the subject's own lean the torso must bend, about
        the hips, to bring each palm target (T, 3) [m, B] within ``fraction`` of the straight
        arm's reach (:attr:`arm_reach`) of the shoulder; 0 where it already is or where bending
        forward does not bring it nearer (a target behind or above the shoulder's swing), and
        where even the full bend is not enough the bend that comes nearest, at most
        ``max_lean``. One standing over a bench bends forward to reach its far side rather than
        locking the arm straight; with a fixed lean the far tools lay up to 0.37 m out of reach.

        Bisection on the lean: the shoulder swings on a circle about the hips, so its distance
        to a target falls with the lean up to the bend that points the trunk at the target
        (``top``; beyond the cap for anything on the table) and rises after it; the search stays
        below ``top``.
        """
        palms = np.asarray(palms, float).reshape(-1, 3)
        limit = fraction * self.arm_reach
        v = palms - self.hip_center
        top = np.clip(np.arctan2(v[:, 0], v[:, 2]) - self.lean, 0.0, float(max_lean))

        def too_far(lean):
            return np.linalg.norm(palms - self.shoulder(side, lean), axis=-1) > limit

        need = too_far(np.zeros(len(palms))) & (top > 0)
        lo, hi = np.zeros(len(palms)), np.where(need, top, 0.0)
        ok_at_top = ~too_far(hi)
        for _ in range(30):   # 30 halvings: below 1e-9 rad
            mid = 0.5 * (lo + hi)
            far = too_far(mid)
            lo, hi = np.where(far, mid, lo), np.where(far, hi, mid)
        return np.where(need, np.where(ok_at_top, hi, top), 0.0)


def anticipated_lean(lean: np.ndarray, rate: float, lead_s: float = LEAN_LEAD_S) -> np.ndarray:
    """(T,) [rad] the lean ``lean`` (T,) at ``rate`` [Hz] as a body performs it, smoothly and
    ahead of need: the running maximum over ±``lead_s`` [s], under a Gaussian of σ =
    ``lead_s`` / 3 (scipy's, to 4σ). So the bend starts about 2.3 ``lead_s`` before the far
    target is reached (``lead_s`` + 4σ) and ends as long after, and no frame gets less than
    99.7 % of what it needs (the Gaussian's mass within ±3σ)."""
    from scipy.ndimage import gaussian_filter1d, maximum_filter1d

    lean = np.asarray(lean, float)
    if not np.any(lean > 0):
        return np.zeros_like(lean)
    w = max(1, int(round(lead_s * rate)))
    return gaussian_filter1d(maximum_filter1d(lean, size=2 * w + 1, mode="nearest"),
                             sigma=w / 3, mode="nearest")


def within_limits(q: np.ndarray, limits: np.ndarray = ARM_LIMITS, tol: float = 1e-9) -> bool:
    return bool(np.all(q >= limits[:, 0] - tol) and np.all(q <= limits[:, 1] + tol))
