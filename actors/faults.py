"""Sensor faults on purpose (issue 8): a sensor actor's publisher that drops frames, sends bursts
of NaN, duplicates and swaps frames (duplicated and out-of-order timestamps), or goes silent.

A sensor actor takes ``faults = "drop=0.2,nan=0.02,dup=0.02,swap=0.02,silent_after=20"`` (any
subset; see :class:`SensorFaults`) and publishes through :class:`FaultyPublisher`. Every choice
comes from a generator seeded by the device's seed, so a faulty run is as reproducible as a clean
one. What the consumers must do with it: reject what does not decode or goes back in time
(counted on ``pad/error/<actor>``), carry on without a silent stream and say so
(``pad/degraded/<actor>``).
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, fields

import msgspec
import numpy as np

NAN_BURST = 5   # frames in a NaN burst


@dataclass(frozen=True)
class SensorFaults:
    drop: float = 0.0          # probability a frame is not sent
    nan: float = 0.0           # probability a burst of NAN_BURST all-NaN frames starts
    dup: float = 0.0           # probability a frame is sent twice (same timestamp)
    swap: float = 0.0          # probability a frame is held back and sent after the next one
    silent_after: float = 0.0  # [s, sensor clock] nothing is sent after this long (0 = never)

    def __post_init__(self):
        for f in ("drop", "nan", "dup", "swap"):
            v = getattr(self, f)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"faults: {f} must be a probability in [0, 1], got {v}")
        if self.silent_after < 0:
            raise ValueError(f"faults: silent_after must be ≥ 0 s, got {self.silent_after}")

    @classmethod
    def parse(cls, text: str) -> "SensorFaults":
        """``"drop=0.2,silent_after=20"`` → SensorFaults; a clear error naming the bad item."""
        known = {f.name for f in fields(cls)}
        kw = {}
        for item in filter(None, (s.strip() for s in text.split(","))):
            name, sep, value = item.partition("=")
            name = name.strip()
            if not sep or name not in known:
                raise ValueError(f"faults: {item!r} is not NAME=VALUE with NAME one of "
                                 f"{', '.join(sorted(known))}")
            try:
                kw[name] = float(value)
            except ValueError:
                raise ValueError(f"faults: {name} needs a number, got {value!r}") from None
            if not math.isfinite(kw[name]):
                raise ValueError(f"faults: {name} needs a finite number, got {value!r}")
        return cls(**kw)

    @property
    def any(self) -> bool:
        return any(getattr(self, f.name) for f in fields(self))


def with_nan(msg):
    """A copy of the message with every float array field filled with NaN — set past the
    schema's own check (a message built with NaN is refused), as a broken device would send."""
    out = copy.copy(msg)
    for f in msg.__struct_fields__:
        v = getattr(msg, f)
        if isinstance(v, np.ndarray) and v.dtype.kind == "f":
            msgspec.structs.force_setattr(out, f, np.full_like(v, np.nan))
    return out


class FaultyPublisher:
    """Stands in for a :class:`pad.bus.Publisher`: ``put(msg, t_src)`` with the faults applied;
    ``counts`` says what was done to how many frames."""

    def __init__(self, pub, faults: SensorFaults, rng: np.random.Generator):
        self.pub, self.faults, self.rng = pub, faults, rng
        self.counts = {"sent": 0, "dropped": 0, "nan": 0, "duplicated": 0, "swapped": 0,
                       "silenced": 0}
        self._t0: int | None = None
        self._nan_left = 0
        self._held = None

    def put(self, msg, t_src: int) -> None:
        f, c = self.faults, self.counts
        self._t0 = t_src if self._t0 is None else self._t0
        if f.silent_after and t_src - self._t0 > f.silent_after * 1e9:
            c["silenced"] += 1
            return
        u = self.rng.random(4)   # one draw per fault and frame: the same frames, whatever is on
        if u[0] < f.drop:
            c["dropped"] += 1
            return
        if self._nan_left == 0 and u[1] < f.nan:
            self._nan_left = NAN_BURST
        if self._nan_left:
            self._nan_left -= 1
            msg = with_nan(msg)
            c["nan"] += 1
        if self._held is None and u[3] < f.swap:
            self._held = (msg, t_src)   # sent after the next frame: its time goes backwards
            c["swapped"] += 1
            return
        self._send(msg, t_src)
        if u[2] < f.dup:
            self._send(msg, t_src)
            c["duplicated"] += 1
        if self._held is not None:
            held, self._held = self._held, None
            self._send(*held)

    def _send(self, msg, t_src: int) -> None:
        self.pub.put(msg, t_src=t_src)
        self.counts["sent"] += 1
