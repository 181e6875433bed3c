"""Table lifting with a human (ch. 2): frames, the reach's correspondence and reproduction, and
Q-learning with guided exploration — pure numpy on arrays, no bus and no simulator.

Frames (Fig. 2.2). A :class:`Frame` is an origin and a rotation whose columns are the frame's axes
in the world W. The dissertation's ``^{X}R_W`` in Eq. 2.2/2.10/2.12 is the rotation taking world
vectors into frame X, i.e. ``Frame.R.T``; :meth:`Frame.to_local` is those equations and
:meth:`Frame.to_world` is Eq. 2.11.

Table: corners 1, 2 at the human's end, 3, 4 at the robot's; Z1 and Z2 are the mid-points of each
end (2.3), the table frame T has its origin at the corners' centroid, x from Z1 to Z2, y across
(corner 1 → corner 2), z up.

Reinforcement (2.3.4): the state is the table's inclination Z2_z − Z1_z in N = 5 bins (Fig. 2.4),
the actions are five hand moves up or down, the reward is Eq. 2.13 and the update Eq. 2.14;
exploration either uniform random or guided by visit counts (Algorithm 1). The continuous-state
variant the dissertation's 2.5 asks for is :class:`LinearQLearner`: the same update on Gaussian
radial-basis features of the inclination and the human end's rise (semi-gradient Q-learning,
Sutton & Barto 10.1) — written here because neither scikit-learn nor scipy has a Q-learner.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: the five discrete hand moves [m] per control step (10 fps): down big, down, hold, up, up big
HAND_MOVES_M = (-0.05, -0.02, 0.0, 0.02, 0.05)
#: Fig. 2.4's five inclination bins of Z2_z − Z1_z [m] (the robot's end against the human's):
#: much lower, lower, level, higher, much higher. The figure's numbers are not in the text; the
#: edges here are where the best move changes — the tilts d at which |d + δ_a| of two adjacent
#: moves are equal, −(δ_a + δ_a+1)/2 — so one action is best across each bin
def tilt_edges(moves) -> tuple[float, ...]:
    """Bin edges where the best of ``moves`` changes: −(δ_a + δ_a+1)/2 (see TILT_EDGES_M)."""
    m = sorted(moves)
    return tuple(sorted(round(-(a + b) / 2, 6) for a, b in zip(m, m[1:])))


TILT_EDGES_M = tilt_edges(HAND_MOVES_M)
N_STATES = len(TILT_EDGES_M) + 1
EXPLORATIONS = ("guided", "random")


# --- frames (Fig. 2.2, Eq. 2.2, 2.10–2.12) ------------------------------------------------------
@dataclass(frozen=True)
class Frame:
    """A frame in W: ``origin`` (3,) and ``R`` (3, 3), columns the frame's axes in W."""

    origin: np.ndarray
    R: np.ndarray

    def to_local(self, p_W: np.ndarray) -> np.ndarray:
        """Eq. 2.2 / 2.10 / 2.12: ``^{X}P = ^{X}R_W (P_W − ^{X}P_W)`` for (…, 3) points."""
        return (np.asarray(p_W, float) - self.origin) @ self.R

    def to_world(self, p_X: np.ndarray) -> np.ndarray:
        """Eq. 2.11: ``P_W = ^{X}R_W⁻¹ ^{X}P + ^{X}P_W``."""
        return np.asarray(p_X, float) @ self.R.T + self.origin

    def matrix(self) -> np.ndarray:
        """The 4×4 pose of the frame in W."""
        G = np.eye(4)
        G[:3, :3], G[:3, 3] = self.R, self.origin
        return G


def _finite(points: np.ndarray, n: int, what: str) -> np.ndarray:
    p = np.asarray(points, float)
    if p.shape != (n, 3):
        raise ValueError(f"{what}: expected ({n}, 3) marker positions, got shape {p.shape}")
    if not np.isfinite(p).all():
        bad = sorted(set(np.nonzero(~np.isfinite(p))[0].tolist()))
        raise ValueError(f"{what}: marker(s) {bad} are not finite")
    return p


def _axes(x: np.ndarray, towards_y: np.ndarray, what: str) -> np.ndarray:
    nx = np.linalg.norm(x)
    if nx < 1e-6:
        raise ValueError(f"{what}: markers coincide, no x axis")
    x = x / nx
    y = towards_y - (towards_y @ x) * x
    ny = np.linalg.norm(y)
    if ny < 1e-6:
        raise ValueError(f"{what}: markers are collinear, no y axis")
    y = y / ny
    return np.stack([x, y, np.cross(x, y)], 1)


def rigid_body_frame(markers: np.ndarray, what: str = "rigid body") -> Frame:
    """A Vicon rigid body from its three markers (2.3): origin at their centroid, x from marker 0
    to marker 1, y toward marker 2 (orthogonalised), z = x × y."""
    m = _finite(markers, 3, what)
    return Frame(m.mean(0), _axes(m[1] - m[0], m[2] - m[0], what))


def table_ends(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(Z1, Z2): the mid-points of the human's end (corners 1, 2) and the robot's (3, 4)."""
    c = _finite(corners, 4, "table corners")
    return (c[0] + c[1]) / 2, (c[2] + c[3]) / 2


def table_frame(corners: np.ndarray) -> Frame:
    """The table frame T from its four corner markers (see the module text)."""
    c = _finite(corners, 4, "table corners")
    z1, z2 = table_ends(c)
    return Frame(c.mean(0), _axes(z2 - z1, c[1] - c[0], "table corners"))


def table_inclination(corners: np.ndarray) -> float:
    """Z2_z − Z1_z [m]: how much higher the robot's end is than the human's."""
    z1, z2 = table_ends(corners)
    return float(z2[2] - z1[2])


class BadMocapFrame(ValueError):
    """A Vicon frame the controller cannot use; the text names the marker and what was wrong."""


def named_markers(names, pos: np.ndarray, visible: np.ndarray | None,
                  wanted: tuple[str, ...]) -> np.ndarray:
    """The rows of ``wanted`` markers of one Vicon frame, (len(wanted), 3); :class:`BadMocapFrame`
    if one is missing, occluded in this frame or not finite."""
    index = {n: i for i, n in enumerate(names)}
    pos = np.asarray(pos, float)
    if pos.ndim != 2 or pos.shape[1] != 3 or len(pos) != len(index) or (
            visible is not None and len(visible) != len(pos)):
        raise BadMocapFrame(f"a frame of {len(index)} names, {len(pos)} positions"
                            + ("" if visible is None else f" and {len(visible)} visibility flags")
                            + ": they must match")
    rows = []
    for w in wanted:
        i = index.get(w)
        if i is None:
            raise BadMocapFrame(f"marker {w!r} is not in the frame")
        if visible is not None and not bool(visible[i]):
            raise BadMocapFrame(f"marker {w!r} is occluded")
        if not np.isfinite(pos[i]).all():
            raise BadMocapFrame(f"marker {w!r} is not finite ({pos[i].tolist()})")
        rows.append(pos[i])
    return np.array(rows)


def mean_frame(frames) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Several Vicon frames of markers that do not move (the robot's torso, the resting table)
    as one: each marker's mean over the frames where it was seen and finite, visible if it was
    seen at least once — √n less noise for the rigid bodies the reach is planned from."""
    frames = list(frames)
    if not frames:
        raise BadMocapFrame("no frames to average")
    names = list(frames[0][0])
    if any(list(f[0]) != names for f in frames):
        raise BadMocapFrame("the frames name different markers")
    pos = np.stack([np.asarray(f[1], float) for f in frames])
    ok = np.stack([np.asarray(f[2], bool) for f in frames]) & np.isfinite(pos).all(2)
    n = ok.sum(0)
    mean = np.where(ok[..., None], pos, 0.0).sum(0) / np.maximum(n, 1)[:, None]
    return names, np.where(n[:, None] > 0, mean, np.nan), n > 0


TABLE_CORNER_MARKERS = tuple(f"table_corner_{k}" for k in range(1, 5))
TORSO_MARKERS = tuple(f"robot_torso_{k}" for k in range(1, 4))


# --- the correspondence problem (2.3.3) ----------------------------------------------------------
def size_bias(human_touch: np.ndarray, robot_touch: np.ndarray) -> np.ndarray:
    """The dimension difference between the human's wrist and the robot's end effector: both touch
    the same point of a fixed object; their markers' positions in that object's frame, (N, 3) and
    (M, 3) (repeated touches) — the bias is mean(robot) − mean(human) (2.3.3, "a constant
    bias")."""
    h, r = np.atleast_2d(np.asarray(human_touch, float)), np.atleast_2d(np.asarray(robot_touch,
                                                                                   float))
    if h.shape[1:] != (3,) or r.shape[1:] != (3,) or not len(h) or not len(r):
        raise ValueError(f"touches must be non-empty (N, 3) arrays, got {h.shape} and {r.shape}")
    return r.mean(0) - h.mean(0)


def mirror_left_to_right(traj: np.ndarray) -> np.ndarray:
    """2.3.3 "Mirroring the trajectory": X and Z kept, Y reversed (in the table frame, whose
    x–z plane is the table's middle)."""
    t = np.array(traj, float)
    t[..., 1] = -t[..., 1]
    return t


def reproduce(mean: np.ndarray, cov: np.ndarray, start: np.ndarray) -> np.ndarray:
    """A reach for a hand starting at ``start`` from the GMR's generalised trajectory (Eq. 2.9):
    the mean, shifted by the start's offset from it in proportion to how loose the constraint
    still is — w(t) = (σ²(t) − σ²_min) / (σ²(0) − σ²_min), σ² = tr Σ̂(t), never rising again
    once it fell — so the hand leaves from
    where it is and ends on the mean where the demonstrations agree (Fig. 2.5: loose at the start,
    tight at the end)."""
    mean, cov = np.asarray(mean, float), np.asarray(cov, float)
    var = np.trace(cov, axis1=1, axis2=2)
    lo = var.min()
    if var[0] - lo <= 1e-12 * max(lo, 1e-12):   # tightest at the start: fade the offset linearly
        w = np.linspace(1.0, 0.0, len(var))
    else:
        w = np.minimum.accumulate(np.clip((var - lo) / (var[0] - lo), 0.0, 1.0))
    return mean + w[:, None] * (np.asarray(start, float) - mean[0])


def reach_targets(mean_T: np.ndarray, cov_T: np.ndarray, start_T: np.ndarray, table_W: Frame,
                  torso_W: Frame, H: np.ndarray) -> np.ndarray:
    """The robot hand's reach in its internal frame RI, (T, 3): :func:`reproduce` in the table
    frame, then Eq. 2.11 (T → W, the table as the Vicon sees it now), Eq. 2.12 (W → RE, the
    torso's rigid body) and the calibration H of Eq. 2.1 (RE → RI)."""
    from .calibration import apply_affine

    traj_T = reproduce(mean_T, cov_T, start_T)
    return apply_affine(H, torso_W.to_local(table_W.to_world(traj_T)))


def direction_in_internal(v_W: np.ndarray, torso_W: Frame, H: np.ndarray) -> np.ndarray:
    """A world direction in RI (unit): ``^{RT}R_W`` then H's linear part."""
    v = np.asarray(H, float)[:3, :3] @ (torso_W.R.T @ np.asarray(v_W, float))
    return v / np.linalg.norm(v)


def mirror_covariance(cov: np.ndarray) -> np.ndarray:
    """Σ of :func:`mirror_left_to_right`'s trajectory: M Σ M with M = diag(1, −1, 1)."""
    M = np.diag([1.0, -1.0, 1.0])
    return M @ np.asarray(cov, float) @ M


# --- reinforcement (2.3.4) -----------------------------------------------------------------------
def inclination_state(tilt_m: float, edges=TILT_EDGES_M) -> int:
    """Fig. 2.4: the bin (0 … N−1) of the inclination ``tilt_m`` = Z2_z − Z1_z [m]."""
    if not np.isfinite(tilt_m):
        raise ValueError(f"inclination must be finite, got {tilt_m}")
    return int(np.digitize(tilt_m, edges))


def lift_reward(tilt_t: float, tilt_next: float) -> float:
    """Eq. 2.13: r = |Z2 − Z1|_t − |Z2 − Z1|_{t+1} (positive when the table became more level)."""
    return float(abs(tilt_t) - abs(tilt_next))


def greedy_policy(Q: np.ndarray) -> np.ndarray:
    """argmax_a Q(s, a) per state; −1 where the maximum is not unique (nothing learned yet)."""
    Q = np.asarray(Q, float)
    best = Q.argmax(1)
    ties = (np.isclose(Q, Q.max(1, keepdims=True))).sum(1) > 1
    return np.where(ties, -1, best)


@dataclass
class QLearner:
    """Tabular Q-learning, Eq. 2.14, with ``exploration`` "guided" (Algorithm 1: the action of
    the state's least-visited pair, ties to the lowest index as argmin has it) or "random"
    (uniform, seeded). Q and Visit start at 0 (Algorithm 1, lines 1–2). ``alpha`` is Eq. 2.14's
    learning rate; 0 means α = 1 / Visit(s, a), the sample-average rate under which tabular
    Q-learning converges (Watkins & Dayan 1992), read off Algorithm 1's own counter."""

    n_states: int = N_STATES
    n_actions: int = len(HAND_MOVES_M)
    alpha: float = 0.0
    gamma: float = 0.5
    exploration: str = "guided"
    seed: int = 0
    Q: np.ndarray = field(init=False)
    visits: np.ndarray = field(init=False)

    def __post_init__(self):
        if self.exploration not in EXPLORATIONS:
            raise ValueError(f"exploration {self.exploration!r} is not one of "
                             f"{', '.join(EXPLORATIONS)}")
        if not (0 <= self.alpha <= 1 and 0 <= self.gamma < 1):
            raise ValueError(f"need 0 ≤ alpha ≤ 1 and 0 ≤ gamma < 1, got {self.alpha}, "
                             f"{self.gamma}")
        self.Q = np.zeros((self.n_states, self.n_actions))
        self.visits = np.zeros((self.n_states, self.n_actions), int)
        self._rng = np.random.default_rng([self.seed, 214])

    def select(self, s: int) -> int:
        """Algorithm 1 line 6 (guided) or a uniform draw (random)."""
        if self.exploration == "guided":
            return int(np.argmin(self.visits[s]))
        return int(self._rng.integers(self.n_actions))

    def update(self, s: int, a: int, r: float, s_next: int) -> None:
        """Algorithm 1 lines 8 and 10: Visit(s, a) += 1; Eq. 2.14."""
        self.visits[s, a] += 1
        alpha = self.alpha or 1.0 / self.visits[s, a]
        self.Q[s, a] += alpha * (r + self.gamma * self.Q[s_next].max() - self.Q[s, a])

    def policy(self) -> np.ndarray:
        return greedy_policy(self.Q)


def optimal_policy(P: np.ndarray, R: np.ndarray, gamma: float, tol: float = 1e-12,
                   counts: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Value iteration on a finite MDP: P (S, A, S) transition probabilities, R (S, A) expected
    rewards → (policy (S,), Q* (S, A)) — the reference the learners are scored against. With the
    model's ``counts`` (S, A), a pair never tried is never optimal."""
    P, R = np.asarray(P, float), np.asarray(R, float)
    untried = np.zeros(R.shape, bool) if counts is None else np.asarray(counts) == 0
    V = np.zeros(P.shape[0])
    for _ in range(100_000):
        Q = np.where(untried, -np.inf, R + gamma * P @ V)
        V_new = np.where(np.isfinite(Q.max(1)), Q.max(1), 0.0)
        if np.abs(V_new - V).max() < tol:
            break
        V = V_new
    return Q.argmax(1), Q


def transition_model(s: np.ndarray, a: np.ndarray, r: np.ndarray, s_next: np.ndarray,
                     n_states: int = N_STATES, n_actions: int = len(HAND_MOVES_M)
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Maximum-likelihood (P, R, counts) of a finite MDP from observed transitions."""
    s, a, s_next = (np.asarray(x, int) for x in (s, a, s_next))
    counts = np.zeros((n_states, n_actions, n_states))
    np.add.at(counts, (s, a, s_next), 1)
    n = counts.sum(2)
    R = np.zeros((n_states, n_actions))
    np.add.at(R, (s, a), np.asarray(r, float))
    with np.errstate(invalid="ignore", divide="ignore"):
        P = np.where(n[..., None] > 0, counts / n[..., None], 1.0 / n_states)
        R = np.where(n > 0, R / np.maximum(n, 1), 0.0)
    return P, R, n


def trials_to_optimal(policies: np.ndarray, optimal: np.ndarray) -> int | None:
    """The trial (1-based) from which the greedy policy equals ``optimal`` in every state and stays
    so to the end of the run; None if it does not (the run is censored). ``policies`` (T, S)."""
    ok = (np.asarray(policies) == np.asarray(optimal)[None]).all(1)
    if not ok[-1]:
        return None
    bad = np.nonzero(~ok)[0]
    return int(bad[-1] + 2) if len(bad) else 1


@dataclass
class LinearQLearner:
    """The continuous-state variant: Q(x, a) = w_a · φ(x), φ normalised Gaussian radial-basis
    functions on a grid over the state x (``centres``: one axis of centres per state dimension,
    ``widths`` per dimension) plus a constant; semi-gradient Q-learning with the update of
    Eq. 2.14; ε-greedy exploration decaying from ``epsilon`` by ``epsilon_decay`` per choice
    (seeded)."""

    moves: tuple = HAND_MOVES_M
    centres: tuple = (tuple(np.linspace(-0.10, 0.10, 21)),)
    widths: tuple = (0.01,)
    alpha: float = 0.2
    gamma: float = 0.2
    epsilon: float = 1.0
    epsilon_decay: float = 0.998
    seed: int = 0

    def __post_init__(self):
        if len(self.centres) != len(self.widths):
            raise ValueError(f"{len(self.centres)} axes of centres but {len(self.widths)} widths")
        grid = np.meshgrid(*[np.asarray(c, float) for c in self.centres], indexing="ij")
        self.c = np.stack([g.ravel() for g in grid], 1)            # (n_centres, d)
        self.w = np.asarray(self.widths, float)
        self.W = np.zeros((len(self.moves), len(self.c) + 1))
        self._rng = np.random.default_rng([self.seed, 215])
        self.eps = self.epsilon

    def features(self, x) -> np.ndarray:
        z = (np.atleast_1d(np.asarray(x, float))[None] - self.c) / self.w
        phi = np.exp(-0.5 * (z ** 2).sum(1))
        return np.append(phi / max(phi.sum(), 1e-12), 1.0)

    def q(self, x) -> np.ndarray:
        return self.W @ self.features(x)

    def greedy(self, x) -> int:
        return int(np.argmax(self.q(x)))

    def select(self, x) -> int:
        a = (int(self._rng.integers(len(self.moves))) if self._rng.random() < self.eps
             else self.greedy(x))
        self.eps *= self.epsilon_decay
        return a

    def update(self, x, a: int, r: float, x_next) -> None:
        phi = self.features(x)
        td = r + self.gamma * self.q(x_next).max() - self.W[a] @ phi
        self.W[a] += self.alpha * td * phi


# --- the controllers -----------------------------------------------------------------------------
class TabularLiftPolicy:
    """The 5-state controller: Fig. 2.4's bin of the inclination → the policy's hand move (hold
    where the policy has not decided)."""

    def __init__(self, policy, moves=HAND_MOVES_M, edges=None):
        self.policy, self.moves = np.asarray(policy, int), tuple(moves)
        self.edges = tilt_edges(moves) if edges is None else tuple(edges)
        if len(self.policy) != len(self.edges) + 1:
            raise ValueError(f"a policy of {len(self.policy)} states for "
                             f"{len(self.edges) + 1} inclination bins")
        if ((self.policy < -1) | (self.policy >= len(self.moves))).any():
            raise ValueError(f"policy entries must be −1 … {len(self.moves) - 1} (one per move), "
                             f"got {self.policy.tolist()}")

    def reset(self) -> None:
        pass

    def state(self, corners: np.ndarray) -> int:
        return inclination_state(table_inclination(corners), self.edges)

    def move(self, corners: np.ndarray) -> float:
        a = self.policy[self.state(corners)]
        return 0.0 if a < 0 else float(self.moves[a])


class ContinuousLiftPolicy:
    """The continuous-state controller: x = (inclination, the human end's rise since the last
    frame) — the second term lets it anticipate the human (the dissertation's 2.5: "if the robot
    can predict human's motion, the performance can be improved") — and the learner's greedy
    move. A frame it cannot use forgets the last Z1 (no rise is known across a gap)."""

    def __init__(self, learner: LinearQLearner):
        self.learner, self.moves = learner, tuple(learner.moves)
        self.z1: float | None = None

    def reset(self) -> None:
        self.z1 = None

    def state(self, corners: np.ndarray) -> np.ndarray:
        z1 = float(table_ends(corners)[0][2])
        rise = 0.0 if self.z1 is None else z1 - self.z1
        self.z1 = z1
        return np.array([table_inclination(corners), rise])

    def move(self, corners: np.ndarray) -> float:
        return float(self.moves[self.learner.greedy(self.state(corners))])


# --- how level and smooth (2.4.2, 2.5) ----------------------------------------------------------
def tilt_rms(tilts: np.ndarray) -> float:
    """RMS of the inclination Z2_z − Z1_z over a run [m]."""
    t = np.asarray(tilts, float)
    return float(np.sqrt(np.mean(t ** 2)))


def jerk_rms(z: np.ndarray, dt: float) -> float:
    """RMS of the third finite difference of a hand's height [m/s³] (the dissertation's "jerks")."""
    z = np.asarray(z, float)
    if len(z) < 4:
        raise ValueError(f"need ≥ 4 samples for a jerk, got {len(z)}")
    return float(np.sqrt(np.mean((np.diff(z, 3) / dt ** 3) ** 2)))
