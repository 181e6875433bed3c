"""Action features: one vector per Kinect frame (20 Hz) from the skeleton, glove and force sensors.

The dissertation's recognizers run at the skeleton's 20 Hz (3.3.2); the glove and the fingertip
force sensors run at 100 Hz (4.2.1), so each feature frame carries the mean of the glove and force
samples since the previous skeleton frame (lost force packets left out of the mean). The feature
groups are those of the decision-level fusion (4.3.2, Fig. 4.6-b): arm joint angles, finger
(and wrist) angles, fingertip forces.

The ``arm`` group is the *motion* of the hand: its position relative to the shoulder in the
torso frame (:func:`pad.core.kinect.hand_in_torso`), minus its own moving average over the last
:data:`POSTURE_TAU_S` seconds (a first-order high-pass). The dissertation fed the four arm joint
angles to its HMMs; here they stay available as the ``posture`` group, but a person's posture at a
table depends on their height and where they stand far more than on the action (measured on the
simulated subjects: 0.3–0.5 rad between subjects for the same action, against 0.05–0.1 rad within
one), and models trained on one subject and tested on others (the dissertation's protocol) carry
over far better on the hand's motion: segment accuracy of arm-only HMMs on the 9 PAD actions,
trained on subject 1 and tested on subjects 2–3, was 0.26 on arm-angle motion and 0.46 on hand
motion.

The wrist angles (roll, pitch, yaw from the glove) are taken as motion in the same way (since
:data:`FEATURES_VERSION` 2): how the wrist is bent while working depends on where the part lies
and on the subject's size, not on the action. ``pad eval fine --seed 4`` / ``--seed 5`` (seeds
never run before) gave 0.71 / 0.73 with the wrist's angles as they are (seed 4: hammering and
wrenching 0.00; seed 5: sawing and rasping), and 0.99 / 1.00 with their posture taken out. A
diagnostic on those sessions (outside the repo) showed why: the trainer's wrist yaw in
hammering was −0.16 rad in one layout, the test subjects' −0.36 to −0.43, at the limit of wrist
deviation where every subject saws, and the fused HMMs took their hammering for sawing.
"""
from __future__ import annotations

import math

import numpy as np

from .kinect import hand_in_torso

#: the 17 features, in order; group → slice below
FEATURES = (
    "shoulder_roll", "shoulder_pitch", "elbow_roll", "elbow_yaw",
    "hand_forward", "hand_lateral", "hand_up",
    "index_roll", "index_pitch", "index_yaw", "thumb_roll", "thumb_pitch", "thumb_yaw",
    "wrist_roll", "wrist_pitch", "wrist_yaw",
    "thumb_force", "index_force", "middle_force", "ring_force",
)
GROUPS = {"posture": tuple(range(0, 4)), "arm": tuple(range(4, 7)),
          "fingers": tuple(range(7, 16)), "force": tuple(range(16, 20))}
#: the wrist's three glove angles, taken as motion (high-passed) like the hand position
WRIST = slice(13, 16)
#: what the features mean, kept in a model file: 2 = the wrist angles as motion (session 15)
FEATURES_VERSION = 2
RATE_HZ = 20.0
POSTURE_TAU_S = 1.5   # [s] time constant of the posture (moving average) taken out of arm motion
_ALPHA = 1.0 / (POSTURE_TAU_S * RATE_HZ)


def high_pass(x: np.ndarray, x0: np.ndarray | None = None) -> np.ndarray:
    """(T, d) ``x`` minus its exponential moving average (time constant :data:`POSTURE_TAU_S`),
    starting from ``x0`` (default: the first frame)."""
    x = np.asarray(x, float)
    e = x[0].copy() if x0 is None else np.asarray(x0, float).copy()
    out = np.empty_like(x)
    for t in range(len(x)):   # a recursive filter, written out so the online one is the same
        e += _ALPHA * (x[t] - e)
        out[t] = x[t] - e
    return out


def feature_indices(names: tuple[str, ...] | list[str]) -> tuple[int, ...]:
    """Indices of feature or group names (``"arm"``, ``"fingers"``, ``"force"`` or single features)."""
    out: list[int] = []
    for n in names:
        if n in GROUPS:
            out.extend(GROUPS[n])
        elif n in FEATURES:
            out.append(FEATURES.index(n))
        else:
            raise ValueError(f"unknown feature {n!r} (groups: {', '.join(GROUPS)}; "
                             f"features: {', '.join(FEATURES)})")
    return tuple(dict.fromkeys(out))


def arm_slice(side: int) -> slice:
    """The acting arm's 4 angles in :data:`pad.schemas.ARM_ANGLES` (left first, then right)."""
    return slice(4, 8) if side == 1 else slice(0, 4)


def feature_stream(joints: np.ndarray, arm_angles: np.ndarray, glove: np.ndarray,
                   force: np.ndarray, force_valid: np.ndarray, side: int, ratio: int = 5
                   ) -> np.ndarray:
    """(T, 20) features at the skeleton rate from whole recordings.

    joints (T, 20, 3) and arm_angles (T, 8) at 20 Hz; glove (T·ratio, 3, 3) and force/force_valid (T·ratio, 4) at
    ``ratio`` × 20 Hz, aligned so that skeleton frame k was taken with high-rate sample k·ratio.
    Frame k averages high-rate samples (k−1)·ratio+1 … k·ratio.
    """
    arm_angles = np.asarray(arm_angles, float)
    T = len(arm_angles)
    g = np.asarray(glove, float).reshape(len(glove), 9)
    f = np.asarray(force, float)
    v = np.asarray(force_valid, bool)
    out = np.empty((T, len(FEATURES)))
    out[:, 0:4] = arm_angles[:, arm_slice(side)]
    out[:, 4:7] = high_pass(hand_in_torso(joints, side))
    hi = np.minimum(np.arange(T) * ratio, len(g) - 1)
    lo = np.maximum(hi - ratio + 1, 0)
    cg = np.vstack([np.zeros((1, 9)), np.cumsum(g, 0)])
    fv = np.where(v, f, 0.0)
    cf = np.vstack([np.zeros((1, 4)), np.cumsum(fv, 0)])
    cn = np.vstack([np.zeros((1, 4)), np.cumsum(v, 0)])
    out[:, 7:16] = (cg[hi + 1] - cg[lo]) / (hi - lo + 1)[:, None]
    out[:, WRIST] = high_pass(out[:, WRIST])
    n = cn[hi + 1] - cn[lo]
    out[:, 16:20] = np.where(n > 0, (cf[hi + 1] - cf[lo]) / np.maximum(n, 1), np.nan)
    # a frame whose force packets were all lost keeps the previous frame's force
    for j in range(16, 20):
        col = out[:, j]
        bad = np.isnan(col)
        if bad.any():
            idx = np.where(~bad, np.arange(T), 0)
            np.maximum.accumulate(idx, out=idx)
            col[:] = np.where(bad, col[idx], col)
            col[np.isnan(col)] = 0.0
    return out


def _hand_in_torso_one(joints: np.ndarray, side: int) -> np.ndarray:
    """:func:`pad.core.kinect.hand_in_torso` for one frame in plain float arithmetic (the
    vectorised version costs ~80 µs of numpy call overhead on a single (20, 3) frame)."""
    J = np.asarray(joints, float)
    if J.shape != (20, 3):
        raise ValueError(f"skeleton joints must have shape (20, 3), got {J.shape}")
    hip, shc, shl, shr = J[0].tolist(), J[2].tolist(), J[4].tolist(), J[8].tolist()
    sh, hand = (shr, J[11].tolist()) if side == 1 else (shl, J[7].tolist())
    up = [shc[i] - hip[i] for i in range(3)]
    n = math.sqrt(sum(v * v for v in up)) or 1.0
    up = [v / n for v in up]
    lat = [shl[i] - shr[i] for i in range(3)]
    d = sum(lat[i] * up[i] for i in range(3))
    lat = [lat[i] - d * up[i] for i in range(3)]
    n = math.sqrt(sum(v * v for v in lat)) or 1.0
    lat = [v / n for v in lat]
    fwd = [lat[1] * up[2] - lat[2] * up[1], lat[2] * up[0] - lat[0] * up[2],
           lat[0] * up[1] - lat[1] * up[0]]
    r = [hand[i] - sh[i] for i in range(3)]
    return np.array([sum(r[i] * fwd[i] for i in range(3)), sum(r[i] * lat[i] for i in range(3)),
                     sum(r[i] * up[i] for i in range(3))])


class FeatureAssembler:
    """Online counterpart of :func:`feature_stream`: glove and force samples are accumulated as
    they arrive, and a skeleton frame closes a feature frame.

    >>> fa = FeatureAssembler(side=-1)
    >>> fa.add_glove(np.zeros((3, 3))); fa.add_force(np.zeros(4), np.ones(4, bool))
    >>> fa.frame(np.zeros((20, 3)), np.zeros(8)).shape
    (20,)
    """

    def __init__(self, side: int):
        if side not in (1, -1):
            raise ValueError(f"side must be 1 (right) or -1 (left), got {side!r}")
        self.side = side
        self._g = np.zeros(9)
        self._ng = 0
        self._f = np.zeros(4)
        self._nf = np.zeros(4)
        self._last_g = np.zeros(9)
        self._last_f = np.zeros(4)
        self._posture: np.ndarray | None = None   # hand position and wrist angles, averaged

    def add_glove(self, angles: np.ndarray) -> None:
        self._g += np.asarray(angles, float).reshape(9)
        self._ng += 1

    def add_force(self, force: np.ndarray, valid: np.ndarray) -> None:
        v = np.asarray(valid, bool)
        self._f += np.where(v, force, 0.0)
        self._nf += v

    def frame(self, joints: np.ndarray, arm_angles: np.ndarray) -> np.ndarray:
        """Close a feature frame at a skeleton frame (joints (20, 3), arm_angles (8,))."""
        x = np.empty(len(FEATURES))
        x[0:4] = np.asarray(arm_angles, float)[arm_slice(self.side)]
        if self._ng:
            self._last_g = self._g / self._ng
        x[7:16] = self._last_g
        # the hand's position and the wrist's angles with their posture taken out, as
        # :func:`high_pass` does offline
        m = np.concatenate([_hand_in_torso_one(joints, self.side), x[WRIST]])
        if self._posture is None:
            self._posture = m.copy()
        self._posture += _ALPHA * (m - self._posture)
        x[4:7], x[WRIST] = (m - self._posture)[:3], (m - self._posture)[3:]
        got = self._nf > 0
        self._last_f = np.where(got, self._f / np.maximum(self._nf, 1), self._last_f)
        x[16:20] = self._last_f
        self._g[:] = 0
        self._ng = 0
        self._f[:] = 0
        self._nf[:] = 0
        return x
