"""The demonstrator's actions, each a hand motion in the frame of the object it acts on.

An action gives, over its duration, the palm path and a base hand orientation in the object's
frame (solved to shoulder/elbow angles by the human model's IK), joint-space overlays of the wrist
and forearm (which move the hand but not the elbow or wrist points the Kinect sees), the index and
thumb angles the glove sees, and the fingertip forces.

The dissertation's confusions hold by construction, because the actions are built from shared
primitives rather than told apart by added noise:

- pour, stir and fill share the arm motion: the same hover at the receptacle (the cup or the bowl;
  pour and fill hold their container at its rim, stir holds the spoon in it, see
  ``scenario.RECEPTACLE``); they differ in the wrist (tilt for pour, a shaking flick for fill,
  circles for stir), which the Kinect's arm angles cannot see;
- sawing and rasping share the arm motion (the same reciprocation) and the grip; only the tool
  differs;
- screwing and fixing share the finger motion (the same twist of index and thumb); screwing presses
  hard, fixing turns a clamp screw lightly;
- drilling keeps the arm still: only the index finger (the trigger) shows force.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from pad.core.anthropometry import Style

TAU = 2 * np.pi

#: index roll, pitch, yaw; thumb roll, pitch, yaw [rad]
RELAXED = np.array([0.0, 0.35, 0.0, 0.0, 0.25, 0.2])
POWER = np.array([0.0, 1.25, 0.0, 0.1, 0.85, 0.35])
PINCH = np.array([0.0, 0.65, 0.05, 0.2, 0.55, 0.55])
#: thumb, index, middle, ring [lbf]
F_NONE = np.zeros(4)
F_POWER = np.array([0.42, 0.5, 0.45, 0.33])
F_PINCH = np.array([0.40, 0.45, 0.04, 0.02])


def _rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


#: base hand orientations in the object frame (hand -z = along the fingers)
FINGERS_FORWARD = _rot_y(-np.pi / 2)                         # thumb up, palm facing in
FINGERS_DOWN = _rot_y(-0.35)                                  # reaching down onto a part
FINGERS_FORWARD_DOWN = _rot_y(-np.pi / 2 + 0.6)


@dataclass(frozen=True)
class Motion:
    """One execution of an action, sampled at ``rate`` Hz (T samples).

    palm : (T, 3) palm centre in the object frame [m]; R_hand : (3, 3) base orientation there;
    overlay : (T, 8) added to the arm joints after IK [rad] (only forearm and wrist are non-zero);
    fingers : (T, 6) [rad]; force : (T, 4) true fingertip force [lbf], before the sensor.
    """

    palm: np.ndarray
    R_hand: np.ndarray
    overlay: np.ndarray
    fingers: np.ndarray
    force: np.ndarray

    @property
    def n(self) -> int:
        return len(self.palm)


@dataclass(frozen=True)
class ActionSpec:
    name: str
    duration_s: float                      # nominal duration (before tempo)
    targets: tuple[str, ...]               # objects it acts on
    tool: str | None                       # tool held, if any
    build: Callable[["_Ctx"], Motion]


@dataclass(frozen=True)
class _Ctx:
    s: np.ndarray          # phase 0..1, (T,)
    t: np.ndarray          # time from the start [s], (T,)
    amp: float             # amplitude factor (subject style × execution)
    rng: np.random.Generator
    grip: float            # force factor of the subject
    mouth: np.ndarray      # the subject's mouth in the object frame [m] (drink, eat)

    def drift(self, scale: float) -> np.ndarray:
        """Slow, smooth wandering of the hand (T, 3) [m], different each execution."""
        ph = self.rng.uniform(0, TAU, 3)
        f = self.rng.uniform(0.3, 0.7, 3)
        return scale * np.stack([np.sin(TAU * f[i] * self.t + ph[i]) for i in range(3)], -1)

    def const(self, v: np.ndarray) -> np.ndarray:
        return np.broadcast_to(np.asarray(v, float), (len(self.s), len(v))).copy()


def _envelope(s: np.ndarray, rise: float = 0.15) -> np.ndarray:
    """0 → 1 → 0 smoothly over the action (holds in the middle)."""
    a = np.clip(s / rise, 0, 1)
    b = np.clip((1 - s) / rise, 0, 1)
    return (3 * a ** 2 - 2 * a ** 3) * (3 * b ** 2 - 2 * b ** 3)


def _overlay(c: _Ctx, **joints: np.ndarray) -> np.ndarray:
    idx = {"pronation": 4, "wrist_flex": 5, "wrist_dev": 6, "wrist_roll": 7}
    out = np.zeros((len(c.s), 8))
    for k, v in joints.items():
        out[:, idx[k]] = v
    return out


# --- shared primitives ---------------------------------------------------------------------------

#: the hover's nominal palm in the frame it is performed in [m]: 4 cm short of the centre (the
#: spoon is over it) and 0.2 m above the base
HOVER_PALM = np.array([-0.04, 0.0, 0.2])


def _hover_above(c: _Ctx) -> np.ndarray:
    """pour / stir / fill: the hand held at the receptacle (:data:`HOVER_PALM`), wandering
    slightly."""
    return HOVER_PALM + c.drift(0.012 * c.amp)


def _reciprocate(c: _Ctx, stroke: float = 0.09, cycles: float = 4.0) -> np.ndarray:
    """sawing / rasping: strokes along the object's x axis at the height of the work."""
    p = np.array([-0.12, 0.0, 0.13]) + c.drift(0.004)
    p[:, 0] += c.amp * stroke * np.sin(TAU * cycles * c.s) * _envelope(c.s, 0.08)
    p[:, 2] -= 0.01 * c.amp * (1 - np.cos(TAU * cycles * c.s)) * _envelope(c.s, 0.08)
    return p


def _twist(c: _Ctx, cycles: float) -> tuple[np.ndarray, np.ndarray]:
    """screwing / fixing: index and thumb turn a handle; the forearm twists with them."""
    w = np.sin(TAU * cycles * c.s) * _envelope(c.s, 0.1)
    fingers = c.const(PINCH)
    fingers[:, 0] += 0.25 * w           # index roll
    fingers[:, 3] += 0.3 * w            # thumb roll
    fingers[:, 5] += 0.3 * w            # thumb yaw
    return fingers, _overlay(c, pronation=0.55 * c.amp * w)


# --- the actions ---------------------------------------------------------------------------------

def _pour(c: _Ctx) -> Motion:
    tilt = _envelope(c.s, 0.3)
    return Motion(_hover_above(c), FINGERS_FORWARD,
                  _overlay(c, pronation=-0.9 * c.amp * tilt, wrist_roll=-0.3 * tilt),
                  c.const(POWER), c.grip * c.const(F_POWER) * 0.8)


def _stir(c: _Ctx) -> Motion:
    e = _envelope(c.s, 0.1)
    ang = TAU * 2.0 * c.t
    fingers = c.const(PINCH)
    return Motion(_hover_above(c), FINGERS_FORWARD,
                  _overlay(c, wrist_flex=0.3 * c.amp * np.sin(ang) * e,
                           wrist_dev=0.2 * c.amp * np.cos(ang) * e),
                  fingers, c.grip * c.const(F_PINCH) * 0.7)


def _fill(c: _Ctx) -> Motion:
    """The coffee can or cereal box held at the receptacle's rim, its contents shaken out by two
    flicks of the wrist."""
    scoop = 0.5 * (1 - np.cos(TAU * 2 * c.s)) * _envelope(c.s, 0.1)
    return Motion(_hover_above(c), FINGERS_FORWARD,
                  _overlay(c, wrist_flex=0.55 * c.amp * scoop, pronation=0.35 * scoop),
                  c.const(POWER), c.grip * c.const(F_POWER) * 0.9)


def _to_mouth(c: _Ctx) -> np.ndarray:
    """drink / eat: from the object up to a hand's breadth in front of the mouth and back."""
    lift = _envelope(c.s, 0.35)
    start = np.array([-0.06, 0.0, 0.06])
    goal = c.mouth + np.array([0.12, 0.0, -0.05])
    return start + lift[:, None] * (goal - start) * min(1.0, 0.9 * c.amp) + c.drift(0.01 * c.amp)


def _drink(c: _Ctx) -> Motion:
    tip = _envelope(c.s, 0.45)
    return Motion(_to_mouth(c), FINGERS_FORWARD, _overlay(c, wrist_flex=-0.4 * tip),
                  c.const(POWER), c.grip * c.const(F_POWER) * 0.7)


def _eat(c: _Ctx) -> Motion:
    return Motion(_to_mouth(c), FINGERS_FORWARD_DOWN,
                  _overlay(c, wrist_flex=0.3 * np.sin(TAU * c.s)), c.const(PINCH),
                  c.grip * c.const(F_PINCH) * 0.5)


def _shake(c: _Ctx) -> Motion:
    e = _envelope(c.s, 0.15)
    p = np.array([-0.05, 0.0, 0.25]) + c.drift(0.01)
    p[:, 2] += 0.05 * c.amp * np.sin(TAU * 3.0 * c.t) * e
    return Motion(p, FINGERS_FORWARD, _overlay(c, wrist_flex=0.35 * np.sin(TAU * 3.0 * c.t) * e),
                  c.const(POWER), c.grip * c.const(F_POWER))


def _hammering(c: _Ctx) -> Motion:
    strikes = 4.0
    up = 0.5 * (1 - np.cos(TAU * strikes * c.s)) * _envelope(c.s, 0.05)
    p = np.array([-0.2, 0.0, 0.1]) + c.drift(0.004)
    p[:, 2] += 0.07 * c.amp * up
    force = c.grip * c.const(F_POWER)
    impact = np.exp(-((np.mod(c.s * strikes + 0.5, 1.0) - 0.5) / 0.03) ** 2) * (c.s > 0.05)
    force += 0.35 * impact[:, None]
    return Motion(p, FINGERS_FORWARD, _overlay(c, wrist_flex=0.45 * c.amp * (up - 0.5)),
                  c.const(POWER), force)


def _screwing(c: _Ctx) -> Motion:
    fingers, overlay = _twist(c, 4.0)
    p = np.array([-0.02, 0.0, 0.2]) + c.drift(0.003)
    p[:, 2] -= 0.015 * c.s
    force = c.grip * np.array([0.8, 0.85, 0.3, 0.2]) * (0.85 + 0.15 * np.abs(overlay[:, 4:5]))
    return Motion(p, FINGERS_DOWN, overlay, fingers, force)


def _fixing(c: _Ctx) -> Motion:
    fingers, overlay = _twist(c, 4.0)
    p = np.array([-0.03, 0.0, 0.17]) + c.drift(0.003)
    force = c.grip * np.array([0.22, 0.25, 0.08, 0.05]) * (0.85 + 0.15 * np.abs(overlay[:, 4:5]))
    return Motion(p, FINGERS_FORWARD_DOWN, overlay, fingers, force)


def _wrenching(c: _Ctx) -> Motion:
    turns = 3.0
    ang = np.deg2rad(30) * c.amp * 0.5 * (1 - np.cos(TAU * turns * c.s)) * _envelope(c.s, 0.05)
    r = 0.16
    p = np.stack([-r * np.cos(ang), -r * np.sin(ang), np.full_like(ang, 0.06)], -1) + c.drift(0.003)
    return Motion(p, FINGERS_FORWARD, _overlay(c, wrist_dev=0.3 * ang), c.const(POWER),
                  c.grip * c.const(F_POWER) * 1.1)


def _sawing(c: _Ctx) -> Motion:
    return Motion(_reciprocate(c), FINGERS_FORWARD, _overlay(c), c.const(POWER),
                  c.grip * c.const(F_POWER))


def _rasping(c: _Ctx) -> Motion:
    return Motion(_reciprocate(c), FINGERS_FORWARD, _overlay(c), c.const(POWER),
                  c.grip * c.const(F_POWER))


def _drilling(c: _Ctx) -> Motion:
    p = np.array([-0.22, 0.0, 0.12]) + c.drift(0.003)
    fingers = c.const(POWER)
    pull = _envelope(c.s, 0.15)
    fingers[:, 2] += 0.15 * pull        # index yaw onto the trigger
    force = np.zeros((len(c.s), 4)) + 0.02
    force[:, 1] = c.grip * 0.75 * pull
    return Motion(p, FINGERS_FORWARD, _overlay(c), fingers, force)


def _inserting(c: _Ctx) -> Motion:
    down = 3 * c.s ** 2 - 2 * c.s ** 3
    p = np.array([-0.01, 0.0, 0.09]) + c.drift(0.002)
    p[:, 2] -= 0.07 * down
    p[:, :2] += 0.004 * np.sin(TAU * 3 * c.s)[:, None] * (1 - down)[:, None]
    return Motion(p, FINGERS_DOWN, _overlay(c), c.const(PINCH), c.grip * c.const(F_PINCH))


def _aligning(c: _Ctx) -> Motion:
    p = np.array([-0.01, 0.0, 0.05]) + c.drift(0.004)
    p[:, :2] += 0.012 * c.amp * np.stack([np.sin(TAU * 1.5 * c.s), np.cos(TAU * c.s)], -1)
    return Motion(p, FINGERS_DOWN,
                  _overlay(c, pronation=0.35 * np.sin(TAU * 1.5 * c.s) * _envelope(c.s, 0.1)),
                  c.const(PINCH), c.grip * c.const(F_PINCH) * 0.8)


BOARDS = ("red board", "blue board", "long board")
ACTIONS: dict[str, ActionSpec] = {a.name: a for a in (
    # breakfast (3.4; objects by Table 3.1)
    ActionSpec("drink", 3.0, ("cup", "milk box", "bowl"), None, _drink),
    ActionSpec("pour", 3.0, ("milk box", "cup", "bowl"), None, _pour),
    ActionSpec("stir", 3.0, ("cup", "milk box", "bowl"), None, _stir),
    ActionSpec("eat", 3.0, ("bowl",), None, _eat),
    ActionSpec("shake", 2.5, ("milk box", "cup", "bowl"), None, _shake),
    ActionSpec("fill", 3.0, ("coffee can", "cereal box"), None, _fill),
    # fine assembly actions (Table 4.1) and PAD's inserting and aligning (5.4.2)
    ActionSpec("hammering", 3.0, ("screw", "bolt") + BOARDS, "hammer", _hammering),
    ActionSpec("screwing", 4.0, ("screw",) + BOARDS, "screwdriver", _screwing),
    ActionSpec("wrenching", 4.0, ("bolt", "nut") + BOARDS, "wrench", _wrenching),
    ActionSpec("sawing", 4.0, BOARDS, "saw", _sawing),
    ActionSpec("drilling", 3.0, BOARDS, "drill", _drilling),
    ActionSpec("rasping", 4.0, BOARDS, "wood planer", _rasping),
    ActionSpec("fixing", 4.0, BOARDS, "G clamp", _fixing),
    ActionSpec("inserting", 2.5, ("bolt", "screw", "nut"), None, _inserting),
    ActionSpec("aligning", 3.0, ("nut", "bolt", "screw"), None, _aligning),
)}

BREAKFAST_ACTIONS = ("drink", "pour", "stir", "eat", "shake", "fill")
FINE_ACTIONS = ("hammering", "screwing", "wrenching", "sawing", "drilling", "rasping", "fixing")
PAD_ACTIONS = FINE_ACTIONS + ("inserting", "aligning")
#: the groups whose motion-only features are meant to be hard to tell apart
HARD_GROUPS = {"pour/stir/fill (arm)": ("pour", "stir", "fill"),
               "sawing/rasping (arm)": ("sawing", "rasping"),
               "screwing/fixing (fingers)": ("screwing", "fixing")}


def get(name: str) -> ActionSpec:
    try:
        return ACTIONS[name]
    except KeyError:
        raise ValueError(f"unknown action {name!r} (known: {', '.join(ACTIONS)})") from None


def execute(name: str, style: Style, rng: np.random.Generator, rate: float,
            mouth: np.ndarray | None = None) -> Motion:
    """One execution of action ``name``: tempo ±20 %, amplitude ±15 % around the subject's style.

    ``mouth`` is the subject's mouth in the object's frame (needed by drink and eat).
    """
    spec = get(name)
    tempo = style.tempo * rng.uniform(0.8, 1.2)
    amp = style.amplitude * rng.uniform(0.85, 1.15)
    n = max(2, int(round(spec.duration_s * tempo * rate)))
    t = np.arange(n) / rate
    mouth = np.array([-0.3, 0.0, 0.45]) if mouth is None else np.asarray(mouth, float)
    return spec.build(_Ctx(np.linspace(0.0, 1.0, n), t, amp, rng, style.grip, mouth))
