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


def test_a_new_part_is_registered_against_the_carried_assembled_model():
    """Table 5.4: once a step puts a new part on the assembly, the reference is CP_k (the last
    assembled model, in the reference part's frame), so the parts already there are cut before
    the new one is registered; S stays in the reference part's frame (Eq. 5.11)."""
    from pad.core.registration import axis_error_deg
    from pad.sims import scans

    rng = np.random.default_rng(3)
    cam = scans.scanner_camera()
    try:
        est = StateEstimator(seed=0)
        for n in ("red board", "bolt", "nut"):
            est.add_model(n, scans.scan_part(n, rng, cam).xyz)
        bolt = scans.pose([0.043, 0.0, 0.020])
        nut = scans.pose([-0.030, 0.0, 0.020])
        cm1 = scans.scan_assembly("red board", {"bolt": bolt}, rng, cam).xyz
        cm2 = scans.scan_assembly("red board", {"bolt": bolt, "nut": nut}, rng, cam).xyz
    finally:
        cam.close()
    assert est.reference_for("bolt", "red board")[0] == "red board"
    r1 = est.estimate(0, "bolt", "red board", cm1)
    assert r1["ok"] and r1["reference_model"] == "red board" and r1["equation"] == "5.11"
    assert est.reference_for("bolt", "red board")[0] == "red board"   # same pair: Eq. 5.10
    assert est.reference_for("nut", "red board")[0] == "CP1"
    r2 = est.estimate(1, "nut", "red board", cm2)
    assert r2["ok"] and r2["reference_model"] == "CP1" and r2["equation"] == "5.11"
    assert np.linalg.norm(r2["S"][:3, 3] - nut[:3, 3]) < 0.002
    assert axis_error_deg(r2["S"], nut, [0, 0, 1]) < 3.0   # a nut's turn about its axis is free
