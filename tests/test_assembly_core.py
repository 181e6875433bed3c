"""The registrar's bookkeeping: a step without a part, an unscanned part or a tiny scan is a
failure with its reason, never an invented state; Eq. 5.10 when the same models repeat."""
from __future__ import annotations

import numpy as np
import pytest

from pad.core.assembly import StateEstimator


def _box(n, size, rng, offset=(0, 0, 0)):
    return rng.uniform(-0.5, 0.5, (n, 3)) * size + offset


def test_failures_carry_their_reason():
    rng = np.random.default_rng(0)
    est = StateEstimator()
    est.add_model("red board", _box(2000, (0.12, 0.08, 0.02), rng))
    cm = _box(2500, (0.12, 0.08, 0.02), rng)
    r = est.estimate(0, "", "red board", cm)
    assert not r["ok"] and "no part was recognized" in r["reason"]
    r = est.estimate(0, "bolt", "red board", cm)
    assert not r["ok"] and "'bolt' was never scanned" in r["reason"]
    est.add_model("bolt", _box(500, (0.018, 0.018, 0.06), rng))
    r = est.estimate(0, "bolt", "red board", cm[:10])
    assert not r["ok"] and "10 points" in r["reason"] and np.array_equal(r["S"], np.eye(4))
    r = est.estimate(0, "bolt", "red board", np.zeros((0, 3)))
    assert not r["ok"] and "0 points" in r["reason"]
