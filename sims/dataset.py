"""``pad dataset generate``: training and test sets of simulated demonstrations, on disk.

One folder per (subject, repeat): the sensor streams as ``.npy`` arrays and ``meta.json`` with the
subject, the scenario, the seeds and the ground-truth segments. Everything is derived from the
seed, and ``.npy`` files carry no timestamps, so the same seed writes the same bytes.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Callable

import numpy as np

from pad.core.anthropometry import Subject

from . import scenario as sc
from . import sensors as M


def generate_one(scenario: str, subject: Subject, repeats: int, seed: int, out: Path) -> dict:
    rng = np.random.default_rng(seed)
    steps, side = sc.steps_for(scenario, rng, repeats)
    tl = sc.render(steps, subject, seed, side=side)
    joints_w = sc.kinect_joints(tl)
    srng = np.random.default_rng([seed, 7])
    kin, glove, force = M.KinectModel(), M.GloveModel(), M.ForceModel()
    stride = int(round(tl.rate / kin.rate_hz))
    skel, tracked, angles = kin.observe(joints_w[::stride], M.camera_pose(), srng)
    g = glove.observe(tl.fingers, tl.q_acting(), srng)
    f, valid = force.observe(tl.force, srng)
    out.mkdir(parents=True, exist_ok=True)
    arrays = {"skeleton_joints": skel, "skeleton_tracked": tracked, "arm_angles": angles,
              "glove_angles": g, "force": f, "force_valid": valid,
              "truth_q_right": tl.q_right, "truth_q_left": tl.q_left,
              "truth_fingers": tl.fingers, "truth_force": tl.force}
    for name, a in arrays.items():
        np.save(out / f"{name}.npy", a)
    meta = {"scenario": scenario, "seed": seed, "repeats": repeats, "side": side,
            "subject": {"id": subject.id, "sex": subject.sex, "height_cm": subject.height_cm,
                        "weight_lb": subject.weight_lb, "style": subject.style.__dict__},
            "rates_hz": {"skeleton": kin.rate_hz, "glove": glove.rate_hz, "force": force.rate_hz,
                         "truth": tl.rate},
            "segments": [s.__dict__ for s in tl.segments],
            "frames": tl.n}
    (out / "meta.json").write_text(json.dumps(meta, indent=1, sort_keys=True))
    return meta


def generate(scenario: str, subjects: tuple[Subject, ...], repeats: int, seed: int, out: Path,
             progress: Callable[[str], None] = lambda s: None) -> list[dict]:
    if scenario not in sc.SCENARIOS:
        raise ValueError(f"unknown scenario {scenario!r} (known: {', '.join(sc.SCENARIOS)})")
    metas = []
    for i, subj in enumerate(subjects):
        for r in range(repeats):
            progress(f"subject {subj.id}, repeat {r + 1}/{repeats}")
            metas.append(generate_one(scenario, subj, 1, seed * 1_000_003 + 1000 * i + r,
                                      out / f"subject-{subj.id}" / f"rep-{r:03d}"))
    return metas
