"""Scenarios: a subject performs a sequence of steps at a table, and we get the whole truth.

A scenario is a list of :class:`Step` (action, target object, tool, reference part). Rendering it
for one subject and seed gives a :class:`Timeline` at ``rate`` Hz: both arms' joint angles (the
acting arm from IK on the hand path, the other at rest with a slight sway), finger angles,
fingertip forces, every object's pose, and the action segments. Between actions the hand reaches,
picks up and puts back tools, carries parts and idles, so nothing arrives pre-segmented.

World frame W is the subject's body frame (origin on the floor between the feet, x forward, y left,
z up [m]); the table top is at :data:`TABLE_HEIGHT`, its edge ``style.stand_off`` in front.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from pad.core.anthropometry import Subject
from pad.core.human import ARM_LIMITS, FINGER_LIMITS, HumanModel, anticipated_lean

from . import actions as A
from . import catalog

TABLE_HEIGHT = 0.90   # [m] a standing work table (kitchen counter height)
#: the table top's corners in W [m] (the rendered table: 0.9 m deep, 1.2 m wide, from x = 0.10)
TABLE_CORNERS = np.array([[0.10, -0.6, TABLE_HEIGHT], [0.10, 0.6, TABLE_HEIGHT],
                          [1.00, 0.6, TABLE_HEIGHT], [1.00, -0.6, TABLE_HEIGHT]])
RATE_HZ = 100.0       # truth rate: the glove's and the force sensors'
#: [m] the table top's far edge (x) and half-width (|y|) in W
TABLE_FAR_X = float(TABLE_CORNERS[:, 0].max())
TABLE_HALF_WIDTH = float(np.abs(TABLE_CORNERS[:, 1]).max())
#: [m] a layout's rows end this far inside the table's side: at its edge, the ±1.5 cm jitter
#: and a 5 mm step of the clearing pass keep every object's centre on the table (a corner may
#: overhang by as much; 2 cm inside put a 185 cm subject's bowl in a second row, its ways to it
#: missed by up to 0.15 m)
SIDE_MARGIN = 0.0
#: [m] each object's place in a layout is jittered by up to this along x and y
LAYOUT_JITTER = 0.015


@dataclass(frozen=True)
class Step:
    """One demonstrated step: ``action`` applied to ``target`` (with ``tool``), ``part2`` the
    reference part it is assembled to (PAD, Table 5.4). A ``fresh`` step is an exercise, not an
    assembly step: its effect on the parts is undone afterwards (the dissertation's subjects
    repeated each action on the same setup, 4.4.2), so repeats do not drive a bolt through the
    table."""

    action: str
    target: str
    tool: str | None = None
    part2: str | None = None
    fresh: bool = False

    def __post_init__(self):
        spec = A.get(self.action)
        catalog.get(self.target)
        if self.target not in spec.targets:
            raise ValueError(f"action {self.action!r} does not act on {self.target!r} "
                             f"(it acts on {', '.join(spec.targets)})")
        for o in (self.tool, self.part2):
            if o is not None:
                catalog.get(o)


@dataclass(frozen=True)
class Segment:
    step: int
    action: str
    target: str
    tool: str | None
    part2: str | None
    t0: float   # [s] from the scenario start
    t1: float


@dataclass
class Timeline:
    """The truth of one rendered scenario, at ``rate`` Hz (T frames)."""

    subject: Subject
    side: int                       # acting arm: 1 right, -1 left
    rate: float
    q_right: np.ndarray             # (T, 8) [rad]
    q_left: np.ndarray              # (T, 8) [rad]
    fingers: np.ndarray             # (T, 6) acting hand [rad]
    force: np.ndarray               # (T, 4) true fingertip force [lbf]
    objects: tuple[str, ...]
    obj_pos: np.ndarray             # (T, N, 3) [m] in W
    obj_yaw: np.ndarray             # (T, N) [rad]
    segments: list[Segment] = field(default_factory=list)
    ik_residual: np.ndarray | None = None   # (T,) palm position error [m] of the acting arm
    lean: np.ndarray | None = None   # (T,) [rad] the torso's bend beyond the subject's own
    #                                  lean (HumanModel.lean_to_reach); None: it never bent

    @property
    def n(self) -> int:
        return len(self.q_right)

    @property
    def duration_s(self) -> float:
        return self.n / self.rate

    def label_at(self) -> np.ndarray:
        """Per frame, the index of the segment being performed, or -1."""
        lab = np.full(self.n, -1)
        for i, s in enumerate(self.segments):
            lab[int(round(s.t0 * self.rate)):int(round(s.t1 * self.rate))] = i
        return lab

    def q_acting(self) -> np.ndarray:
        return self.q_right if self.side == 1 else self.q_left


def _minjerk(n: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)
    return 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5


class _Builder:
    """Accumulates the hand path, the acting hand's signals and object poses, frame by frame."""

    def __init__(self, model: HumanModel, side: int, rate: float, rng: np.random.Generator,
                 layout: dict[str, tuple[np.ndarray, float]]):
        self.m, self.side, self.rate, self.rng = model, side, rate, rng
        self.names = tuple(layout)
        self.pos = {k: v[0].copy() for k, v in layout.items()}
        self.yaw = {k: v[1] for k, v in layout.items()}
        rest = model.arm_fk(model.rest, side)
        self.palm, self.R = rest.palm.copy(), rest.R_hand.copy()
        self.idle_palm, self.idle_R = rest.palm.copy(), rest.R_hand.copy()
        self.chunks: list[dict] = []
        self.carrying: str | None = None
        self.carry_offset = np.zeros(3)
        self.fingers = A.RELAXED.copy()
        self.t = 0.0
        self.segments: list[Segment] = []

    # object frame ↔ world
    def frame(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        return self.pos[name], _rz(self.yaw[name])

    def _mirror(self, p: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.side == 1:
            return p, R
        M = np.diag([1.0, -1.0, 1.0])
        return p * np.array([1.0, -1.0, 1.0]), M @ R @ M

    def _emit(self, palms, Rs, overlay, fingers, force, label: int | None = None):
        n = len(palms)
        poses = {k: np.broadcast_to(self.pos[k], (n, 3)).copy() for k in self.names}
        if self.carrying is not None:
            poses[self.carrying] = palms + self.carry_offset
        held = self.names.index(self.carrying) if self.carrying is not None else -1
        self.chunks.append(dict(palm=palms, R=Rs, overlay=overlay, fingers=fingers, force=force,
                                pos=np.stack([poses[k] for k in self.names], 1),
                                carried=np.full(n, held),
                                yaw=np.tile([self.yaw[k] for k in self.names], (n, 1))))
        if self.carrying is not None:
            self.pos[self.carrying] = poses[self.carrying][-1].copy()
        self.palm, self.R = palms[-1].copy(), Rs[-1].copy()
        self.fingers = fingers[-1].copy()
        self.t += n / self.rate

    def move(self, palm1: np.ndarray, R1: np.ndarray, duration: float, fingers1=None,
             force=A.F_NONE):
        n = max(2, int(round(duration * self.rate)))
        w = _minjerk(n)[:, None]
        palms = self.palm + w * (palm1 - self.palm)
        slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([self.R, R1])))
        Rs = slerp(w[:, 0]).as_matrix()
        f1 = self.fingers if fingers1 is None else fingers1
        fingers = self.fingers + w * (f1 - self.fingers)
        self._emit(palms, Rs, np.zeros((n, 8)), fingers, np.tile(force, (n, 1)))

    def idle(self, duration: float):
        n = max(2, int(round(duration * self.rate)))
        ph = self.rng.uniform(0, 2 * np.pi, 3)
        t = np.arange(n) / self.rate
        sway = 0.004 * np.stack([np.sin(0.8 * t + ph[i]) - np.sin(ph[i]) for i in range(3)], -1)
        self._emit(self.palm + sway, np.tile(self.R, (n, 1, 1)), np.zeros((n, 8)),
                   np.tile(self.fingers, (n, 1)), np.tile(A.F_NONE, (n, 1)))

    def hand_pose_at(self, name: str, offset: np.ndarray, R_local: np.ndarray):
        p_o, R_o = self._mirror(offset, R_local)
        origin, R_obj = self.frame(name)
        return origin + R_obj @ p_o, R_obj @ R_o

    def act(self, step_i: int, step: Step, frame_obj: str, motion: A.Motion):
        origin, R_obj = self.frame(frame_obj)
        M = np.array([1.0, -1.0, 1.0]) if self.side == -1 else np.ones(3)
        palms = origin + (motion.palm * M) @ R_obj.T
        _, R_base = self._mirror(np.zeros(3), motion.R_hand)
        Rs = np.tile(R_obj @ R_base, (motion.n, 1, 1))
        t0 = self.t
        self._emit(palms, Rs, motion.overlay, motion.fingers, motion.force)
        self.segments.append(Segment(step_i, step.action, step.target, step.tool, step.part2,
                                     t0, self.t))

    def finish(self) -> dict:
        cat = {k: np.concatenate([c[k] for c in self.chunks]) for k in self.chunks[0]}
        return cat


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


# --- what each step does to the objects (Table 5.4) ------------------------------------------------

HOLES = catalog.HOLES
BOLT_STANDS_OUT = 0.034   # [m] an inserted bolt stands 34 mm proud until hammered (S_2)


def layout_for(steps: list[Step], side: int, style_stand_off: float,
               rng: np.random.Generator, reach: float = 1.0) -> dict[str, tuple[np.ndarray, float]]:
    """Place every object the steps use on the table, on the acting hand's side (across the
    centre line when that side is full), with jitter.

    ``reach`` scales the layout (a short subject keeps things closer: height / 1.75 m).
    """
    names = []
    for s in steps:
        for o in (s.part2, s.target, s.tool, receptacle(s)):
            if o is not None and o not in names:
                names.append(o)
    x0 = style_stand_off + 0.10 * reach
    # rows across the acting hand's side, spaced by each object's width: 4 cm between
    # neighbours, a row as deep as its deepest object + 4 cm; the short objects (parts, breakfast
    # things) and every part, long or not, first (in the front row, as far as it holds them), the
    # long tools (and the cereal box) after them, handles forward: a long board behind the tools
    # lay beyond the subjects' reach (the arm's IK missed the saw strokes on it by 13-19 cm for
    # three of the four test subjects of ch. 4). An elongated object lies along the table's depth, a tool's handle towards the
    # subject, within ±0.1 rad, any other faces the subject (its x axis radial) within ±0.25 rad
    # (:func:`_facing`); the turned footprints are then cleared of each other (below)
    order = sorted(names, key=lambda n: (catalog.get(n).kind != "part"
                                         and catalog.get(n).size[0] > LONG_M, names.index(n)))
    # a row ends at 0.62 × reach from the centre line or at the table's side (SIDE_MARGIN),
    # whichever is nearer (a tall subject's rows ran past the table: a wrench wholly beside it).
    # When the acting side's row is full, a part goes to the front row across the centre line
    # while that holds it, and an object whose centre would lie past the far edge (it would
    # fall) to the rows across the centre line (the nine PAD actions' objects do not fit on one
    # side of the table: a short subject's went three rows deep, the last beyond the table)
    spot: dict[str, tuple[float, float]] = {}
    budget = min(0.62 * reach, TABLE_HALF_WIDTH - SIDE_MARGIN)
    rows = {b: {"x": x0, "y": 0.06 * reach, "depth": 0.0, "row": 0} for b in (-side, side)}

    def fits(r: dict, w: float) -> bool:
        return r["y"] + w <= budget or r["depth"] == 0

    def new_row(r: dict) -> None:
        r.update(x=r["x"] + (r["depth"] + 0.04), y=0.06 * reach, depth=0.0, row=r["row"] + 1)

    def past_far(x_centre: float) -> bool:   # jittered, the centre could lie past the far edge
        return x_centre + LAYOUT_JITTER > TABLE_FAR_X

    for name in order:
        sx, sy, _ = catalog.get(name).size
        w = max(sy, 0.03)
        band, part = -side, catalog.get(name).kind == "part"
        # a part the acting side's front row does not hold (full, or a short tool sorted among
        # the parts opened a second row) goes to the front row across the centre line
        if part and (rows[band]["row"] > 0 or not fits(rows[band], w)) \
                and rows[side]["row"] == 0 and fits(rows[side], w):
            band = side
        elif not fits(rows[band], w):
            new_row(rows[band])
        if band == -side and past_far(rows[band]["x"] + sx / 2):
            band = side
            if not fits(rows[band], w):
                new_row(rows[band])
        r = rows[band]
        if past_far(r["x"] + sx / 2):
            raise ValueError(f"the table does not hold the layout: no room for {name!r} on "
                             "either side (its centre would lie past the far edge)")
        spot[name] = (r["x"] + sx / 2, band * (r["y"] + w / 2))
        r["y"] += w + 0.04
        r["depth"] = max(r["depth"], sx)
    spots = [spot[n] for n in names]
    out, turn = {}, {}
    for name, (x, y) in zip(names, spots):   # jitter within the 4 cm gaps
        p = np.array([x + rng.uniform(-LAYOUT_JITTER, LAYOUT_JITTER),
                      y + rng.uniform(-LAYOUT_JITTER, LAYOUT_JITTER), TABLE_HEIGHT])
        turn[name] = rng.uniform(-0.25, 0.25)
        out[name] = (p, _facing(name, p, turn[name]))
    # an object turned from the row's direction spans more of the row than its width (a wrench
    # beside a screwdriver, both turned ~55° to face the subject, went through it): in the order
    # the rows were filled, one that comes within LAYOUT_CLEARANCE of those before it moves along
    # its row, away from the centre line, until it is clear, or, where that would take it past
    # the row's end, to the start of a new row behind all of those on its side of the centre
    # line (the ones before it keep their places; one after it may then have to move in its turn)
    placed: list[np.ndarray] = []
    for name in order:
        p, yaw = out[name]
        away = np.sign(p[1])      # its side of the centre line
        for _ in range(400):
            poly = footprint_polygon(name, p, yaw)
            if all(polygon_gap(poly, q) >= LAYOUT_CLEARANCE for q in placed):
                break
            if np.abs(poly[:, 1]).max() > budget and placed:
                half = np.abs(poly - p[:2]).max(0)
                for sgn in (away, -away):    # a new row on its side, or else across the line
                    mine = [q[:, 0].max() + 0.04 for q in placed
                            if np.sign(q[:, 1].mean()) == sgn]
                    x = max(mine, default=x0) + half[0]
                    if not past_far(x):
                        break
                else:
                    raise ValueError(f"the table does not hold the layout: no clear place for "
                                     f"{name!r} (a new row behind the others would put its "
                                     "centre past the far edge on either side)")
                away = sgn
                p = np.array([x, away * (0.06 * reach + half[1]), p[2]])
            else:
                p = p + [0.0, away * 0.005, 0.0]
            yaw = _facing(name, p, turn[name])
        else:
            raise ValueError(f"no clear place on the table for {name!r}")
        placed.append(poly)
        out[name] = (p, yaw)
    return out


#: [m] an object longer than this is long: a long tool (and the cereal box) is laid behind the
#: short objects
LONG_M = 0.16
#: an object at least this many times as long as it is wide is elongated: it lies along the
#: table's depth (:func:`_facing`)
ELONGATED = 2.0
#: an elongated object's turn from the table's depth, as a share of the layout's ±0.25 rad jitter
ALONG_TURN = 0.4


def _facing(name: str, p: np.ndarray, turn: float) -> float:
    """[rad] The yaw of catalog object ``name`` laid at ``p`` [m, W] with jitter ``turn``: an
    elongated object (the tools, the long and blue boards, the G clamp, the cereal box) along
    the table's depth (x), a tool's handle towards the subject, as such things are laid side by
    side (turned to face the subject, one at the row's end spans up to two thirds of the row: a
    45 cm saw at 50°, 34 cm); any other (the red board, the milk box, the round ones) faces the
    subject, its x axis radial."""
    sx, sy, _ = catalog.get(name).size
    if sx >= ELONGATED * sy:
        return float(ALONG_TURN * turn)
    return float(np.arctan2(p[1], p[0]) + turn)


#: [m] the least gap between two objects' footprints in a layout: its 4 cm gaps less twice the
#: ±1.5 cm jitter
LAYOUT_CLEARANCE = 0.01


def footprint_polygon(name: str, pos, yaw: float) -> np.ndarray:
    """(K, 2) corners [m, W], in order, of catalog object ``name``'s footprint at ``pos`` turned
    by ``yaw``: its base box, or for a rotationally symmetric object the 16-gon around its
    circle."""
    o = catalog.get(name)
    if o.symmetric:
        r = max(o.size[:2]) / 2 / np.cos(np.pi / 16)
        a = np.arange(16) * (2 * np.pi / 16)
        pts = np.c_[r * np.cos(a), r * np.sin(a)]
    else:
        hx, hy = o.size[0] / 2, o.size[1] / 2
        pts = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    c, s = np.cos(yaw), np.sin(yaw)
    return pts @ np.array([[c, s], [-s, c]]) + np.asarray(pos, float)[:2]


def polygon_gap(a: np.ndarray, b: np.ndarray) -> float:
    """[m] The distance between two convex polygons (corners in order), 0 if they overlap.
    (Separating axes, then the nearest vertex–edge pair: a few lines, where a geometry library
    would be a dependency for one test of a layout.)"""
    for p in (a, b):
        e = np.roll(p, -1, 0) - p
        n = np.c_[e[:, 1], -e[:, 0]]
        pa, pb = a @ n.T, b @ n.T
        if np.any((pa.max(0) < pb.min(0)) | (pb.max(0) < pa.min(0))):
            break
    else:
        return 0.0

    def to_edges(x, p):
        s0, d = p, np.roll(p, -1, 0) - p
        length2 = (d * d).sum(1)      # a repeated corner: a zero-length edge, its end point
        t = np.clip(np.einsum("ijk,jk->ij", x[:, None] - s0[None], d)
                    / np.where(length2 > 0, length2, 1.0), 0, 1)
        return np.linalg.norm(x[:, None] - (s0[None] + t[..., None] * d[None]), axis=2).min()

    return float(min(to_edges(a, b), to_edges(b, a)))


def render(steps: list[Step], subject: Subject, seed: int, *, side: int = -1,
           rate: float = RATE_HZ) -> Timeline:
    """Perform ``steps`` as ``subject`` (same seed → identical timeline)."""
    if side not in (1, -1):
        raise ValueError(f"side must be 1 (right) or -1 (left), got {side}")
    if not steps:
        raise ValueError("a scenario needs at least one step")
    rng = np.random.default_rng(seed)
    model = HumanModel(subject)
    style = subject.style
    b = _Builder(model, side, rate, rng, layout_for(steps, side, style.stand_off, rng,
                                                    reach=subject.height_m / 1.75))
    b.idle(rng.uniform(0.5, 1.0))
    for i, step in enumerate(steps):
        before = ({k: v.copy() for k, v in b.pos.items()}, dict(b.yaw)) if step.fresh else None
        tempo = style.tempo * rng.uniform(0.85, 1.15)
        origin, R_obj = b.frame(step.target)
        mouth_w = model.shoulder_center + model.R_torso @ np.array(
            [0.1, 0.0, 0.6 * (model.seg.head_height - model.seg.shoulder_height)])
        mouth_o = R_obj.T @ (mouth_w - origin)
        if side == -1:
            mouth_o = mouth_o * np.array([1.0, -1.0, 1.0])
        motion = A.execute(step.action, style, rng, rate, mouth_o)
        frame_obj = step.target
        carry = step.action in ("inserting", "aligning")
        held = step.action in HELD_ACTIONS
        homes = {o: (b.pos[o].copy(), b.yaw[o]) for o in (step.tool, step.target)
                 if o is not None}
        if held:   # lift the cup / milk box: it moves with the hand through the action
            p, R = b.hand_pose_at(step.target, np.asarray(catalog.get(step.target).grip)
                                  + [-0.04, 0, 0], A.FINGERS_FORWARD)
            b.move(p, R, 0.9 * tempo, A.POWER)
            b.carrying = step.target
            b.carry_offset = b.pos[step.target] - b.palm
            # the motion is in the frame of where the object stood (or of the receptacle), not
            # of the object moving with the hand (that frame moved the path by the lift: the
            # palm jumped 4-21 cm in one frame at the start of every drink, pour and shake)
            frame_obj = _pour_site(b, step) if receptacle(step) else _home_site(b, step.target)
        if carry:
            # pick the part up, carry it to its place on the reference part
            p, R = b.hand_pose_at(step.target, np.array([-0.01, 0, 0.06]), A.FINGERS_DOWN)
            b.move(p, R, 0.9 * tempo, A.PINCH)
            b.carrying = step.target
            b.carry_offset = b.pos[step.target] - b.palm
            frame_obj = _place_target(b, step)
        if step.tool is not None:
            p, R = b.hand_pose_at(step.tool, np.array([-0.02, 0, 0.08]), A.FINGERS_FORWARD)
            b.move(p, R, 0.9 * tempo, A.POWER)
            b.carrying = step.tool
            b.carry_offset = b.pos[step.tool] - b.palm
        start_p, start_R = b.hand_pose_at(frame_obj, motion.palm[0], motion.R_hand)
        hold = 0.1 * A.F_POWER if b.carrying else A.F_NONE
        b.move(start_p, start_R, 1.0 * tempo, motion.fingers[0], force=hold)
        b.act(i, step, frame_obj, motion)
        _apply_effect(b, step, frame_obj)
        for o, grip in ((step.tool, np.array([-0.02, 0, 0.08])),
                        (step.target if held else None,
                         np.asarray(catalog.get(step.target).grip) + [-0.04, 0, 0])):
            if o is None:
                continue
            # put it back where it was: the hand goes to its grip there, and lets go
            b.pos[o], b.yaw[o] = homes[o][0].copy(), homes[o][1]
            home = b.hand_pose_at(o, grip, A.FINGERS_FORWARD)
            b.pos[o] = b.palm + b.carry_offset
            b.move(*home, 0.9 * tempo, A.POWER, force=0.1 * A.F_POWER)
            b.carrying = None
            b.pos[o], b.yaw[o] = homes[o][0].copy(), homes[o][1]
        b.carrying = None
        if before is not None:   # a fresh part for the next repeat
            b.pos.update(before[0])
            b.yaw.update(before[1])
        b.move(b.idle_palm + rng.uniform(-0.02, 0.02, 3), b.idle_R, 0.8 * tempo, A.RELAXED)
        b.idle(rng.uniform(0.4, 1.2))
    return _solve(b, model, subject, side, rate, rng)


def _place_target(b: _Builder, step: Step) -> str:
    """For inserting/aligning, the motion happens at the hole of the reference part; returns the
    name of a pseudo-object standing there (the hole), added to the layout."""
    ref = step.part2 or "red board"
    origin, R = b.frame(ref)
    hole_i = 0 if step.target == "bolt" else 1
    hx, hy = HOLES.get(ref, HOLES["red board"])[hole_i]
    # the nut is aligned to the hole on the board (Fig. 5.10 d) that the screw then goes
    # through (Eq. 5.16-5.17: S_4 and S_5 at the same place): it rests on the board's top
    z = catalog.get(ref).size[2] + {"bolt": BOLT_STANDS_OUT, "nut": 0.0}.get(step.target, 0.02)
    name = f"{ref}/hole{hole_i}"
    # a site: a frame to act in, not an object (it is not in the object list)
    b.pos[name] = origin + R @ np.array([hx, hy, z])
    b.yaw[name] = b.yaw[ref]
    return name


def _home_site(b: _Builder, name: str) -> str:
    """A site where ``name`` stands now (before it is lifted): the frame of a held action."""
    site = f"{name}/home"
    b.pos[site], b.yaw[site] = b.pos[name].copy(), b.yaw[name]
    return site


def _pour_site(b: _Builder, step: Step) -> str:
    """For pour and fill, the site whose hover (:data:`actions.HOVER_PALM`) holds the container
    in the hand at its receptacle: on the near side, its centre above the receptacle's rim, its
    base :data:`RIM_CLEARANCE_M` above it, as one holds a milk box to tip it into a cup."""
    into = receptacle(step)
    origin, R = b.frame(into)
    size = catalog.get(into).size
    base = origin + R @ np.array([-0.5 * size[0], 0.0, size[2] + RIM_CLEARANCE_M])
    site = f"{into}/rim"
    b.pos[site] = base - b.carry_offset - R @ A.HOVER_PALM
    b.yaw[site] = b.yaw[into]
    return site


def _apply_effect(b: _Builder, step: Step, frame_obj: str) -> None:
    """The part's new pose after the action (the bolt sinks 34 mm when hammered, turns 30° when
    wrenched; an inserted part rests at its hole)."""
    if step.action in ("inserting", "aligning"):
        b.pos[step.target] = b.pos[frame_obj].copy()
        b.yaw[step.target] = b.yaw[frame_obj]
    elif step.action == "hammering" and step.target == "bolt":
        b.pos["bolt"] = b.pos["bolt"] - np.array([0, 0, BOLT_STANDS_OUT])
    elif step.action == "wrenching":
        b.yaw[step.target] += np.deg2rad(30)
    elif step.action == "screwing" and step.target == "screw":
        b.pos["screw"] = b.pos["screw"] - np.array([0, 0, 0.015])
        b.yaw["screw"] += 4 * np.pi


#: breakfast actions done with the object in the hand (lifted from the table and put back)
HELD_ACTIONS = ("drink", "pour", "shake", "fill")
#: where pour and fill empty the container they hold (3.4: milk and coffee into the cup, cereal
#: into the bowl; pour(cup) and pour(bowl), which Table 3.1 allows, into the other one). Stir
#: works in the container itself. So the three hard actions happen at the same place (3.4.2:
#: "they have similar motion features")
RECEPTACLE = {"milk box": "cup", "coffee can": "cup", "cereal box": "bowl", "cup": "bowl",
              "bowl": "cup"}
RIM_CLEARANCE_M = 0.02   # a held container's base above the receptacle's rim


def receptacle(step: Step | Segment) -> str | None:
    """The object a pour or fill step empties its container into (None for other steps)."""
    return RECEPTACLE.get(step.target) if step.action in ("pour", "fill") else None


IK_RATE_HZ = 25.0   # IK is solved at this rate and the joint angles interpolated (C2 spline)


def _solve(b: _Builder, model: HumanModel, subject: Subject, side: int, rate: float,
           rng: np.random.Generator) -> Timeline:
    from scipy.interpolate import CubicSpline

    d = b.finish()
    n = len(d["palm"])
    step = max(1, int(round(rate / IK_RATE_HZ)))
    keys = np.unique(np.r_[np.arange(0, n, step), n - 1])
    # the torso bends over the table for what lies beyond the arm's reach (none: the fixed lean)
    lean = anticipated_lean(model.lean_to_reach(d["palm"], side), rate)
    bent = bool(np.any(lean > 0))
    q_keys, _ = model.solve_trajectory(d["palm"][keys], d["R"][keys], side, q0=model.rest,
                                       lean=lean[keys] if bent else None)
    q_act = CubicSpline(keys, q_keys, axis=0)(np.arange(n))
    q_act = np.clip(q_act + d["overlay"], ARM_LIMITS[:, 0], ARM_LIMITS[:, 1])
    # what the hand really did, against what was asked (position of the palm before overlays)
    miss = model.arm_fk(np.clip(q_act - d["overlay"], ARM_LIMITS[:, 0], ARM_LIMITS[:, 1]),
                        side, lean if bent else None).palm - d["palm"]
    res = np.linalg.norm(miss, axis=1)
    # an object in the hand goes where the hand went: where the arm cannot follow the asked path
    # (a saw stroke beyond the subject's reach missed it by up to 0.2 m) the tool stays in the
    # hand instead of going on along the path without it. With the torso bent over the table
    # the ways to the 9-action sessions' back-row tools miss by at most 78 mm (0.36-0.37 m
    # without), and such a tool joins the hand at pick-up and returns to its home at put-down by
    # what is left
    # (``pad sim reach`` prints these misses per subject and action)
    pos = d["pos"].copy()
    held = np.flatnonzero(d["carried"] >= 0)
    pos[held, d["carried"][held]] += miss[held]
    t = np.arange(n) / rate
    ph = rng.uniform(0, 2 * np.pi, 8)
    q_other = model.rest + 0.02 * np.sin(0.5 * t[:, None] + ph[None, :])
    q_other = np.clip(q_other, ARM_LIMITS[:, 0], ARM_LIMITS[:, 1])
    if bent:   # the other hand stays where it hung, not carried by the torso into the table
        rest = model.arm_fk(q_other[keys], -side)
        q_o, _ = model.solve_trajectory(rest.palm, rest.R_hand, -side, q0=q_other[keys[0]],
                                        lean=lean[keys])
        q_o = np.clip(CubicSpline(keys, q_o, axis=0)(np.arange(n)), ARM_LIMITS[:, 0],
                      ARM_LIMITS[:, 1])
        q_other = np.where((lean > 0)[:, None], q_o, q_other)
    q_right, q_left = (q_act, q_other) if side == 1 else (q_other, q_act)
    fingers = np.clip(d["fingers"], FINGER_LIMITS[:, 0], FINGER_LIMITS[:, 1])
    return Timeline(subject, side, rate, q_right, q_left, fingers,
                    np.clip(d["force"], 0.0, None), b.names, pos, d["yaw"], b.segments, res,
                    lean if bent else None)


# --- the dissertation's scenarios ----------------------------------------------------------------

def pad_task() -> list[Step]:
    """The six-step assembly of Table 5.4 (p1 is the reference part)."""
    return [Step("inserting", "bolt", None, "red board"),
            Step("hammering", "bolt", "hammer", "red board"),
            Step("wrenching", "bolt", "wrench", "red board"),
            Step("aligning", "nut", None, "red board"),
            Step("inserting", "screw", None, "red board"),
            Step("screwing", "screw", "screwdriver", "red board")]


def four_step_task() -> list[Step]:
    """The four scripts of ch. 6 (Table 6.1): insert and hammer the bolt, insert and drive the screw."""
    return [Step("inserting", "bolt", None, "red board"),
            Step("hammering", "bolt", "hammer", "red board"),
            Step("inserting", "screw", None, "red board"),
            Step("screwing", "screw", "screwdriver", "red board")]


#: the parts each action is done on in the sessions of ch. 4 / 5.4.2: one each, except inserting,
#: which Table 5.4 does with the bolt and with the screw (Fig. 5.10 a, e), so its training
#: repetitions alternate between them — P(A | P, T) then knows both (Eq. 4.6-4.9)
FINE_TARGETS = {"hammering": ("bolt",), "screwing": ("screw",), "wrenching": ("bolt",),
                "sawing": ("long board",), "drilling": ("blue board",), "rasping": ("long board",),
                "fixing": ("red board",), "inserting": ("bolt", "screw"), "aligning": ("nut",)}


def fine_session(actions: tuple[str, ...], repeats: int, rng: np.random.Generator) -> list[Step]:
    """Ch. 4 / 5.4.2 sessions: each action repeated, in a shuffled order, with its tool, on its
    parts in turn (:data:`FINE_TARGETS`)."""
    seq = [(a, FINE_TARGETS[a][k % len(FINE_TARGETS[a])]) for a in actions for k in range(repeats)]
    rng.shuffle(seq)
    out = []
    for a, target in seq:
        spec = A.get(a)
        part2 = "red board" if a in ("inserting", "aligning") else None
        out.append(Step(a, target, spec.tool, part2, fresh=True))
    return out


#: the breakfast routine's habitual order (Fig. 3.8): each step's successors and their weights
BREAKFAST_ORDER = {
    "start": [(("fill", "coffee can"), 0.7), (("fill", "cereal box"), 0.3)],
    ("fill", "coffee can"): [(("pour", "milk box"), 0.8), (("stir", "cup"), 0.2)],
    ("pour", "milk box"): [(("stir", "cup"), 0.7), (("shake", "milk box"), 0.3)],
    ("shake", "milk box"): [(("stir", "cup"), 1.0)],
    ("stir", "cup"): [(("drink", "cup"), 1.0)],
    ("drink", "cup"): [(("pour", "cup"), 0.6), (("fill", "cereal box"), 0.4)],
    ("pour", "cup"): [(("fill", "cereal box"), 1.0)],
    ("fill", "cereal box"): [(("pour", "bowl"), 0.5), (("stir", "bowl"), 0.5)],
    ("pour", "bowl"): [(("stir", "bowl"), 0.6), (("eat", "bowl"), 0.4)],
    ("stir", "bowl"): [(("eat", "bowl"), 1.0)],
    ("eat", "bowl"): [(("drink", "bowl"), 0.4), ("end", 0.6)],
    ("drink", "bowl"): [("end", 1.0)],
}


def breakfast_routine(rng: np.random.Generator, max_steps: int = 12) -> list[Step]:
    """One breakfast (ch. 3) drawn from the habitual order: pour before drink, fill before pour."""
    state, out = "start", []
    while len(out) < max_steps:
        options = BREAKFAST_ORDER[state]
        weights = np.array([w for _, w in options])
        state = options[rng.choice(len(options), p=weights / weights.sum())][0]
        if state == "end":
            break
        out.append(Step(state[0], state[1]))
    return out


def breakfast_session(rng: np.random.Generator, each: int) -> list[Step]:
    """Breakfast routines, one after another, until every action of ch. 3 has been performed at
    least ``each`` times — 3.4.1: each subject "was asked to do breakfast routine several times
    until enough actions were collected for each action type". A fixed number of routines
    leaves the rare ones short: shake, which follows pour(milk box) 3 times in 10, came twice
    in 12 routines."""
    out: list[Step] = []
    counts = dict.fromkeys(A.BREAKFAST_ACTIONS, 0)
    while min(counts.values()) < each:
        for step in breakfast_routine(rng):
            out.append(step)
            counts[step.action] += 1
    return out


#: assembly operations of the PAD actions (5.4.2) as chains whose order is fixed by the work —
#: a bolt is inserted before it is hammered and hammered before it is wrenched, a screw inserted
#: before it is driven, a board sawn before its edge is planed — with the chance that a routine
#: includes each chain, and what must be done first: the board is clamped (fixing) before
#: anything is assembled on it, the nut aligned once the bolt is in. Table 5.4's task is one of
#: the routines it draws. A habit, not a rule of the dissertation (ch. 5 trained no high level):
#: the simulated assemblers go on with the chain they are on with chance KEEP_ON_CHAIN, else
#: take any ready chain alike (that one included).
ASSEMBLY_CHAINS = {
    "clamp": ((("fixing", "red board"),), 0.4, ()),
    "board": ((("sawing", "long board"), ("rasping", "long board")), 0.4, ()),
    "drill": ((("drilling", "blue board"),), 0.3, ()),
    "bolt": ((("inserting", "bolt"), ("hammering", "bolt"), ("wrenching", "bolt")), 0.8,
             ("clamp",)),
    "nut": ((("aligning", "nut"),), 0.6, ("clamp", ("bolt", 1))),
    "screw": ((("inserting", "screw"), ("screwing", "screw")), 0.8, ("clamp",)),
}
KEEP_ON_CHAIN = 0.7
ON_THE_REFERENCE = ("bolt", "nut", "screw")


def assembly_routine(rng: np.random.Generator) -> list[Step]:
    """One assembly drawn from :data:`ASSEMBLY_CHAINS`: each chain included with its chance (the
    nut only with the bolt; at least one of the bolt and the screw), then, step by step, the
    next operation of a chain whose prerequisites are done (a chain name: all of it; (name, n):
    its first n operations) — the chain of the previous step with chance :data:`KEEP_ON_CHAIN`,
    else any ready one alike (that one included). The parts go onto the red board (Table 5.4's
    reference)."""
    names = list(ASSEMBLY_CHAINS)
    while True:
        chosen = [n for n in names if rng.random() < ASSEMBLY_CHAINS[n][1]]
        if "nut" in chosen and "bolt" not in chosen:
            chosen.remove("nut")
        if "bolt" in chosen or "screw" in chosen:
            break
    done = dict.fromkeys(chosen, 0)

    def ready(n: str) -> bool:
        ops, _, needs = ASSEMBLY_CHAINS[n]
        if done[n] >= len(ops):
            return False
        for need in needs:
            name, upto = need if isinstance(need, tuple) else (need, None)
            if name in done:
                full = len(ASSEMBLY_CHAINS[name][0])
                if done[name] < (full if upto is None else upto):
                    return False
        return True

    out, last = [], None
    while any(ready(n) for n in chosen):
        cands = [n for n in chosen if ready(n)]
        n = last if last in cands and rng.random() < KEEP_ON_CHAIN else cands[
            int(rng.integers(len(cands)))]
        action, target = ASSEMBLY_CHAINS[n][0][done[n]]
        done[n] += 1
        last = n
        out.append(Step(action, target, A.get(action).tool,
                        "red board" if target in ON_THE_REFERENCE else None))
    return out


SCENARIOS = ("pad", "four-step", "fine", "pad-actions", "breakfast", "assembly")


def default_repeats(name: str) -> int:
    """The repeats a scenario's session takes when none are asked for: an ``assembly`` session
    is one routine (:func:`steps_for`), the others repeat their actions twice."""
    return 1 if name == "assembly" else 2


def steps_for(name: str, rng: np.random.Generator, repeats: int = 1) -> tuple[list[Step], int]:
    """(steps, acting side) of a named scenario.

    ``pad``: Table 5.4; ``four-step``: ch. 6; ``fine``: the 7 actions of ch. 4, ``pad-actions``:
    the 9 of 5.4.2 (each ``repeats`` times, shuffled); ``breakfast``: routines of ch. 3 until each
    of its actions has been performed at least ``repeats`` times (:func:`breakfast_session`);
    ``assembly``: one assembly routine of the PAD actions (:func:`assembly_routine`; ``repeats``
    must be 1: a routine changes the parts, a second would start on a built assembly).
    The dissertation's glove and force sensors were on the left hand (4.4.1), its breakfast
    actions right-handed (3.4).
    """
    if repeats < 1:
        raise ValueError(f"repeats must be ≥ 1, got {repeats}")
    if name == "pad":
        return pad_task(), -1
    if name == "four-step":
        return four_step_task(), -1
    if name == "fine":
        return fine_session(A.FINE_ACTIONS, repeats, rng), -1
    if name == "pad-actions":
        return fine_session(A.PAD_ACTIONS, repeats, rng), -1
    if name == "breakfast":
        return breakfast_session(rng, repeats), 1
    if name == "assembly":
        if repeats != 1:
            raise ValueError(f"an assembly session is one routine (repeats 1), got {repeats}")
        return assembly_routine(rng), -1
    raise ValueError(f"unknown scenario {name!r} (known: {', '.join(SCENARIOS)})")


def session_seed(seed: int, role: str, i: int = 0) -> int:
    """The seed of one session of an evaluation run with ``seed``: the training subject's
    ``"train"`` session, its ``"held"``-out one, or test subject ``i``'s ``"test"`` session."""
    offsets = {"train": 1, "held": 2, "test": 10 + i}
    if role not in offsets:
        raise ValueError(f"role must be one of {', '.join(offsets)}, got {role!r}")
    return seed * 1000 + offsets[role]


def session(scenario: str, subject: Subject, repeats: int, seed: int) -> Timeline:
    """One session of a named scenario (:func:`steps_for`) performed by ``subject``; its steps
    and its performance drawn from one ``seed``."""
    rng = np.random.default_rng(seed)
    steps, side = steps_for(scenario, rng, repeats)
    return render(steps, subject, seed, side=side)


def kinect_joints(tl: Timeline) -> np.ndarray:
    """The 20 Kinect joints (T, 20, 3) [m] in W of every frame of a timeline."""
    return HumanModel(tl.subject).kinect_joints(tl.q_right, tl.q_left, tl.lean)
