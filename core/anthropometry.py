"""Subjects and their segment lengths, from height and weight.

Segment lengths are fixed fractions of body height (Drillis & Contini's ratios as tabulated by
Winter); weight enters through the body-mass index, which widens the shoulders and slows the tempo
a little. The subject profiles are those of dissertation Tables 3.6 (breakfast) and 4.8 (fine
assembly actions); :func:`random_subjects` draws new ones from a seed.

References
----------
D. A. Winter, *Biomechanics and Motor Control of Human Movement*, 4th ed., Wiley 2009, Fig. 4.1
(segment lengths as fractions of height H).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

LB_TO_KG = 0.45359237
HEIGHT_RANGE_CM = (150.0, 195.0)   # the generator's range (issue 3)
VALID_HEIGHT_CM = (120.0, 220.0)   # what the model accepts at all
VALID_WEIGHT_LB = (60.0, 400.0)

# Winter, Fig. 4.1: fractions of height H
UPPER_ARM = 0.186
FOREARM = 0.146
HAND = 0.108
SHOULDER_HEIGHT = 0.818
HIP_HEIGHT = 0.530
KNEE_HEIGHT = 0.285
ANKLE_HEIGHT = 0.039
SHOULDER_WIDTH = 0.259   # biacromial breadth
HIP_WIDTH = 0.191
HEAD_CENTER = 0.936      # height of the head's centre (Kinect "head" joint)
FOOT = 0.152


@dataclass(frozen=True)
class Style:
    """How one subject moves, beyond body size (drawn per subject, fixed across executions).

    tempo : duration factor of every action (1 = nominal; > 1 slower).
    amplitude : scale of every action's motion amplitude.
    elbow_out : preferred elbow abduction [rad] (the IK's posture bias).
    lean : forward lean of the torso standing at the table [rad] (for what lies beyond the
        arm it bends further, :meth:`pad.core.human.HumanModel.lean_to_reach`).
    stand_off : distance of the hip centre from the table edge [m].
    grip : scale of fingertip forces.
    """

    tempo: float = 1.0
    amplitude: float = 1.0
    elbow_out: float = 0.25
    lean: float = 0.08
    stand_off: float = 0.15
    grip: float = 1.0


@dataclass(frozen=True)
class Subject:
    """A demonstrator: id, sex, height [cm], weight [lb] and movement style."""

    id: str
    sex: str
    height_cm: float
    weight_lb: float
    style: Style = field(default_factory=Style)

    def __post_init__(self):
        lo, hi = VALID_HEIGHT_CM
        if not lo <= self.height_cm <= hi:
            raise ValueError(f"subject {self.id!r}: height {self.height_cm} cm is outside "
                             f"[{lo:g}, {hi:g}] cm")
        lo, hi = VALID_WEIGHT_LB
        if not lo <= self.weight_lb <= hi:
            raise ValueError(f"subject {self.id!r}: weight {self.weight_lb} lb is outside "
                             f"[{lo:g}, {hi:g}] lb")
        if self.sex not in ("male", "female"):
            raise ValueError(f"subject {self.id!r}: sex {self.sex!r} is not 'male' or 'female'")

    @property
    def height_m(self) -> float:
        return self.height_cm / 100.0

    @property
    def bmi(self) -> float:
        return self.weight_lb * LB_TO_KG / self.height_m ** 2


@dataclass(frozen=True)
class Segments:
    """Segment lengths and joint heights [m] of one subject (standing, torso frame at the feet)."""

    upper_arm: float
    forearm: float
    hand: float
    shoulder_height: float
    shoulder_half_width: float
    hip_height: float
    hip_half_width: float
    knee_height: float
    ankle_height: float
    head_height: float
    foot: float


def segments(subject: Subject) -> Segments:
    """Segment lengths by Winter's height fractions; shoulder width grows 1 % per BMI point over 22."""
    h = subject.height_m
    widen = 1.0 + 0.01 * (subject.bmi - 22.0)
    return Segments(UPPER_ARM * h, FOREARM * h, HAND * h, SHOULDER_HEIGHT * h,
                    0.5 * SHOULDER_WIDTH * h * widen, HIP_HEIGHT * h, 0.5 * HIP_WIDTH * h * widen,
                    KNEE_HEIGHT * h, ANKLE_HEIGHT * h, HEAD_CENTER * h, FOOT * h)


def _style_for(rng: np.random.Generator, bmi: float) -> Style:
    return Style(tempo=float(np.clip(rng.normal(1.0, 0.08) + 0.01 * (bmi - 23), 0.8, 1.25)),
                 amplitude=float(np.clip(rng.normal(1.0, 0.08), 0.8, 1.2)),
                 elbow_out=float(np.clip(rng.normal(0.25, 0.08), 0.05, 0.5)),
                 lean=float(np.clip(rng.normal(0.08, 0.04), 0.0, 0.2)),
                 stand_off=float(np.clip(rng.normal(0.15, 0.03), 0.1, 0.22)),
                 grip=float(np.clip(rng.normal(1.0, 0.1), 0.75, 1.25)))


def _table(rows, seed: int) -> tuple[Subject, ...]:
    rng = np.random.default_rng(seed)
    out = []
    for sid, sex, h, w in rows:
        style = _style_for(rng, w * LB_TO_KG / (h / 100) ** 2)
        out.append(Subject(sid, sex, float(h), float(w), style))
    return tuple(out)


#: Table 3.6 (breakfast study); subject 1 is the trainer. Styles are drawn from fixed seeds.
BREAKFAST_SUBJECTS = _table([("1", "male", 177, 180), ("2", "female", 155, 100),
                             ("3", "male", 185, 190), ("4", "male", 170, 160)], seed=36)
#: Table 4.8 (fine manipulative actions); subject 1 is the trainer.
FINE_SUBJECTS = _table([("1", "male", 177, 180), ("2", "female", 155, 100),
                        ("3", "male", 185, 190), ("4", "male", 168, 140),
                        ("5", "male", 177, 170)], seed=48)


def random_subjects(n: int, seed: int) -> tuple[Subject, ...]:
    """``n`` new subjects: height uniform in 150–195 cm, BMI ~ N(24, 3) clipped to 18–35."""
    if n < 0:
        raise ValueError(f"number of subjects must be ≥ 0, got {n}")
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        h = float(rng.uniform(*HEIGHT_RANGE_CM))
        bmi = float(np.clip(rng.normal(24.0, 3.0), 18.0, 35.0))
        w = bmi * (h / 100) ** 2 / LB_TO_KG
        sex = "female" if rng.random() < 0.5 else "male"
        out.append(Subject(f"r{seed}-{i}", sex, round(h, 1), round(w, 1), _style_for(rng, bmi)))
    return tuple(out)


def subject_set(spec: str) -> tuple[Subject, ...]:
    """Parse ``breakfast``, ``fine``, ``breakfast:1,3``, or ``random:N:SEED`` into subjects."""
    name, sep, rest = spec.partition(":")
    if name == "random":
        n, _, seed = rest.partition(":")
        try:
            n_, seed_ = int(n), int(seed or 0)
        except ValueError:
            raise ValueError(f"subjects {spec!r}: expected random:N:SEED with integers") from None
        if n_ < 1 or seed_ < 0:
            raise ValueError(f"subjects {spec!r}: expected random:N:SEED with N ≥ 1 and "
                             "SEED ≥ 0")
        return random_subjects(n_, seed_)
    table = {"breakfast": BREAKFAST_SUBJECTS, "fine": FINE_SUBJECTS}.get(name)
    if table is None:
        raise ValueError(f"subjects {spec!r}: expected breakfast, fine or random:N:SEED "
                         "(optionally :ID,ID)")
    if not rest:
        if sep:   # "fine:" — ids were meant and none came
            raise ValueError(f"subjects {spec!r}: no ids after ':' (e.g. {name}:2,3)")
        return table
    ids = rest.split(",")
    twice = sorted({i for i in ids if ids.count(i) > 1})
    if twice:
        raise ValueError(f"subjects {spec!r}: subject {twice[0]!r} is listed twice")
    unknown = [i for i in ids if i not in {s.id for s in table}]
    if unknown:
        raise ValueError(f"subjects {spec!r}: no subject {unknown[0]!r} in the {name} table "
                         f"(ids {', '.join(s.id for s in table)})")
    return tuple(s for s in table if s.id in ids)
