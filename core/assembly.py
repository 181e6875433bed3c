"""The registrar's bookkeeping around :mod:`pad.core.registration` (5.3.1, Table 5.4): which
models exist, which equation applies, and a clear reason whenever there is no state."""
from __future__ import annotations

import numpy as np

from .registration import carry_forward, estimate_state, rotational_symmetry


class StateEstimator:
    """Part models scanned before the task; one state per step from the assembled model.

    Eq. 5.10 applies when a step acts on the same pair of models as the step before (the
    previous estimate is then the starting state), Eq. 5.11 otherwise. The reference model is
    carried forward as Table 5.4 does: once a step puts a new part on the assembly, its
    reference is CP_k — the assembled model of the last estimated step k, brought into the
    reference part's frame (Eq. 5.1-5.3) — not the bare reference part, so the parts already
    assembled are explained by the reference and cut before the new part is registered (a small
    new part cannot slide onto one already there). S stays in the reference part's frame: CP_k
    is expressed in it.
    """

    def __init__(self, seed: int = 0, min_points: int = 30):
        self.seed, self.min_points = seed, min_points
        self.models: dict[str, np.ndarray] = {}
        # (part1, part2, the state, the reference model's name and cloud) of the last estimate
        self._previous: tuple[str, str, object, str, np.ndarray] | None = None
        self._carried: tuple[str, np.ndarray] | None = None   # (CP_k name, cloud in P2's frame)
        self._symmetry: dict[str, object] = {}   # model name → its rotational symmetry, found once

    def symmetry(self, name: str, xyz: np.ndarray):
        """The rotational symmetry of model ``name`` (computed on first use: a model does not
        change during the task)."""
        if name not in self._symmetry:
            self._symmetry[name] = rotational_symmetry(xyz) if len(xyz) >= self.min_points \
                else None
        return self._symmetry[name]

    def add_model(self, name: str, xyz: np.ndarray) -> None:
        self.models[name] = np.asarray(xyz, float)
        self._symmetry.pop(name, None)

    def reference_for(self, part1: str, part2: str) -> tuple[str, np.ndarray]:
        """The reference model the next step on (``part1``, ``part2``) registers: the previous
        step's when the pair is the same (Eq. 5.10), else the carried CP_k, else ``part2``'s
        Lazy Susan scan."""
        if self._previous and self._previous[:2] == (part1, part2):
            return self._previous[3], self._previous[4]
        if self._carried and self._previous and self._previous[1] == part2:
            return self._carried
        return part2, self.models[part2]

    def estimate(self, step: int, part1: str, part2: str, assembled: np.ndarray) -> dict:
        """{ok, reason, S, fitness, rmse, ambiguous, equation, reference_model, time_s} for one
        step."""
        fail = lambda why: {"ok": False, "reason": why, "S": np.eye(4), "fitness": 0.0,  # noqa
                            "rmse": 0.0, "ambiguous": [], "equation": "",
                            "reference_model": "", "time_s": 0.0}
        if not part1:
            return fail("no part was recognized for this step")
        for name in (part1, part2):
            if name not in self.models:
                return fail(f"part {name!r} was never scanned on the Lazy Susan")
        assembled = np.asarray(assembled, float)
        if assembled.ndim != 2 or assembled.shape[1:] != (3,) or len(assembled) < self.min_points:
            return fail(f"the assembled part's scan has {len(assembled)} points "
                        f"(at least {self.min_points} needed)")
        prev = None
        if self._previous and self._previous[:2] == (part1, part2):
            prev = self._previous[2]
        ref_name, ref_xyz = self.reference_for(part1, part2)
        r = estimate_state(ref_xyz, self.models[part1], assembled, previous=prev,
                           seed=self.seed + step,
                           reference_sym=self.symmetry(ref_name, ref_xyz),
                           part_sym=self.symmetry(part1, self.models[part1]))
        if not r.ok:
            return {**fail(f"registration failed ({r.stage}): {r.reason}"),
                    "reference_model": ref_name, "time_s": r.time_s}
        self._previous = (part1, part2, r, ref_name, ref_xyz)
        # CP_{step+1}: this assembled model in the reference part's frame
        self._carried = (f"CP{step + 1}", carry_forward(assembled, r.T_ref))
        return {"ok": True, "reason": "", "S": r.S, "fitness": float(r.part.fitness),
                "rmse": float(r.part.rmse), "ambiguous": [r.ambiguous_angle]
                if r.symmetry_ambiguous and r.ambiguous_angle else [],
                "equation": "5.10" if r.case == 1 else "5.11", "reference_model": ref_name,
                "time_s": float(r.time_s)}
