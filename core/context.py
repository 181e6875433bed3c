"""Which object the hand is working on (dissertation 3.4.1: "according to the relative position
of the human's hand and the object, the object to be manipulated can be determined")."""
from __future__ import annotations

import numpy as np

HOLD_RADIUS_M = 0.08   # the hand within this (table-plane) distance of an object ...
HOLD_HEIGHT_M = 0.22   # ... and at most this high above its base is at it
DWELL_FRAMES = 8       # ... for this many frames in a row (passing over an object is not using it)
STACK_M = 0.01         # objects this close in the plane are one stack (a screw through a nut)


def manipulated_objects(hand: np.ndarray, objects: np.ndarray, reach: float | None = None,
                        moved: float | None = None, hold_radius: float = HOLD_RADIUS_M
                        ) -> np.ndarray:
    """(T,) index of the manipulated object at each frame, −1 for none.

    hand (T, 3) and objects (T, N, 3) in one frame with z up [m]. By default the object nearest
    the hand in the table plane while the hand is within ``hold_radius`` of one, and the last such
    object while the hand is away (lifting a cup to the mouth). With ``reach`` (a tool in the
    hand): the nearest object within that 3-D distance, no holding; with ``moved``, only objects at
    least that far from their position at frame 0.
    """
    hand = np.asarray(hand, float)
    objects = np.asarray(objects, float)
    if objects.ndim != 3 or objects.shape[0] != hand.shape[0] or objects.shape[2] != 3:
        raise ValueError(f"objects must be (T, N, 3) with T = {hand.shape[0]}, "
                         f"got {objects.shape}")
    T, N, _ = objects.shape
    if N == 0:
        return np.full(T, -1)
    ok = np.ones((T, N), bool)
    if moved is not None:
        ok &= np.linalg.norm(objects - objects[:1], axis=-1) >= moved
    if reach is not None:
        d = np.linalg.norm(objects - hand[:, None], axis=-1)
        d = np.where(ok & (d <= reach), d, np.inf)
        k = d.argmin(1)
        return np.where(np.isfinite(d[np.arange(T), k]), k, -1)
    tracker = DwellTracker(hold_radius)
    out = np.full(T, -1)
    for t in range(T):
        out[t] = tracker.update(hand[t], objects[t], ok[t])
    return out


class DwellTracker:
    """The online form of :func:`manipulated_objects` (default mode), one frame at a time: the
    object the hand last dwelt at (within ``hold_radius`` in the plane, :data:`HOLD_HEIGHT_M`
    above, :data:`DWELL_FRAMES` frames in a row), else the one nearest in the plane; of a stack
    (objects within :data:`STACK_M` of each other in the plane), the top one."""

    def __init__(self, hold_radius: float = HOLD_RADIUS_M):
        self.hold_radius = hold_radius
        self.last, self.run, self.run_k = -1, 0, -1

    def reset(self, k: int = -1) -> None:
        self.last, self.run, self.run_k = k, 0, -1

    def update(self, hand: np.ndarray, objects: np.ndarray, ok: np.ndarray | None = None) -> int:
        if len(objects) == 0:
            return -1
        d = np.linalg.norm(objects[:, :2] - hand[None, :2], axis=-1)
        if ok is not None:
            d = np.where(ok, d, np.inf)
        k = int(d.argmin())
        if not np.isfinite(d[k]):
            return self.last
        stack = np.flatnonzero(d <= d[k] + STACK_M)
        if len(stack) > 1:   # objects stacked at one place: the hand works on the top one
            k = int(stack[np.argmax(objects[stack, 2])])
        if d[k] <= self.hold_radius and hand[2] - objects[k, 2] <= HOLD_HEIGHT_M:
            self.run = self.run + 1 if k == self.run_k else 1
            self.run_k = k
            if self.run >= DWELL_FRAMES:
                self.last = k
        else:
            self.run, self.run_k = 0, -1
        return self.last if self.last >= 0 else k
