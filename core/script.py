"""Skill scripts (dissertation 5.2.2, Eq. 5.6, 5.7, 5.19): Σ = (Σ_1 … Σ_n),
Σ_i = ⟨A_i, T_i, P1_i, P2_i, S_i⟩ — action, tool (N/A when none), the part acted on, the reference
part it is assembled to, and the assembly state: the pose of P1 in P2's frame after the action.

The file is JSON, meant to be read and edited by a person::

    {"format": "pad.SkillScript", "version": 1, "meta": {...},
     "steps": [{"index": 0, "action": "inserting", "tool": null, "part1": "bolt",
                "part2": "red board",
                "state": {"T": [[...4 numbers...] × 4],
                          "D_x_mm": 43.0, "D_y_mm": 0.1, "D_z_mm": 20.0,
                          "psi_deg": 0.2, "theta_deg": -0.1, "phi_deg": 1.0},
                "status": "ok" | "failed", "reason": "",
                "t_start_ns": ..., "t_end_ns": ...,
                "confidence": {"action": 0.93, "registration_fitness": 0.81,
                               "registration_rmse_mm": 1.6},
                "ambiguous": ["phi"]}, ...]}

``T`` is authoritative; the six numbers are its Eq. 5.9 reading (a check rejects a file where they
disagree). A failed step has no state (``"state": null``) and says why.
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

FORMAT = "pad.SkillScript"
VERSION = 1
#: [m] the farthest part1 may sit from part2 in a state: the two touch once assembled, and the
#: catalog's largest object is 0.45 m long (the saw), so a metre is past any real assembly and
#: short of the mistake it catches, millimetres written into T (25 for 0.025)
MAX_OFFSET_M = 1.0
STATE_KEYS = ("D_x_mm", "D_y_mm", "D_z_mm", "psi_deg", "theta_deg", "phi_deg")


class ScriptError(ValueError):
    """A script file that does not follow the format; the text names the step and field."""


def state_numbers(T: np.ndarray) -> dict[str, float]:
    """{D_x, D_y, D_z [mm], ψ, θ, φ [deg]} of a 4×4 state (Eq. 5.8, 5.9)."""
    T = np.asarray(T, float)
    R = T[:3, :3]
    return {"D_x_mm": round(float(T[0, 3]) * 1000, 3), "D_y_mm": round(float(T[1, 3]) * 1000, 3),
            "D_z_mm": round(float(T[2, 3]) * 1000, 3),
            "psi_deg": round(math.degrees(math.atan2(R[2, 1], R[2, 2])), 3),
            "theta_deg": round(-math.degrees(math.asin(max(-1.0, min(1.0, R[2, 0])))), 3),
            "phi_deg": round(math.degrees(math.atan2(R[1, 0], R[0, 0])), 3)}


@dataclass
class SkillStep:
    index: int
    action: str
    tool: str | None
    part1: str
    part2: str
    T: np.ndarray | None                 # 4×4 [m], None when the step failed
    status: str = "ok"                   # "ok" | "failed"
    reason: str = ""
    t_start_ns: int = 0
    t_end_ns: int = 0
    confidence: dict = field(default_factory=dict)
    ambiguous: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        d = asdict(self)
        d.pop("T")
        d["state"] = None if self.T is None else {
            "T": [[round(float(v), 6) for v in row] for row in np.asarray(self.T)],
            **state_numbers(self.T)}
        return d


@dataclass
class SkillScript:
    steps: list[SkillStep]
    meta: dict = field(default_factory=dict)

    def to_json(self) -> str:
        return json.dumps({"format": FORMAT, "version": VERSION, "meta": self.meta,
                           "steps": [s.to_dict() for s in self.steps]}, indent=1)

    def write(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(self.to_json() + "\n")
        return path

    def table(self) -> list[tuple[str, ...]]:
        """Rows of Eq. 5.19: i, A, T, P1, P2, S = {D_x, D_y, D_z [mm], ψ, θ, φ [°]}."""
        rows = []
        for s in self.steps:
            if s.T is None:
                st = f"failed: {s.reason}"
            else:
                n = state_numbers(s.T)
                st = ("{%.1f mm, %.1f mm, %.1f mm, %.2f°, %.2f°, %.2f°}"
                      % tuple(n[k] for k in STATE_KEYS))
                if s.ambiguous:
                    st += f" (ambiguous: {', '.join(s.ambiguous)})"
            rows.append((str(s.index + 1), s.action or "?", s.tool or "N/A", s.part1 or "?",
                         s.part2 or "?", st))
        return rows


def parse(text: str, where: str = "script", actions: tuple[str, ...] | None = None,
          objects: tuple[str, ...] | None = None) -> SkillScript:
    """Read and validate a script; every problem raises :class:`ScriptError` naming the field
    (``actions``/``objects``: the known vocabularies; None = not checked). Step indexes are
    integers ≥ 0, each greater than the one before (a step the compiler never got is a gap)."""
    try:
        d = json.loads(text)
    except ValueError as e:
        raise ScriptError(f"{where}: not JSON ({e})") from None
    if not isinstance(d, dict):
        raise ScriptError(f"{where}: expected a JSON object at the top")
    if d.get("format") != FORMAT:
        raise ScriptError(f"{where}: format is {d.get('format')!r}, expected {FORMAT!r}")
    if d.get("version") != VERSION:
        raise ScriptError(f"{where}: version {d.get('version')!r} is not {VERSION}")
    if not isinstance(d.get("steps"), list):
        raise ScriptError(f"{where}: 'steps' must be a list")
    steps = []
    for i, s in enumerate(d["steps"]):
        at = f"{where}: steps[{i}]"
        if not isinstance(s, dict):
            raise ScriptError(f"{at}: expected an object")
        for k, typ in (("action", str), ("part1", str), ("part2", str), ("status", str)):
            if not isinstance(s.get(k), typ):
                raise ScriptError(f"{at}.{k}: expected a string, got {s.get(k)!r}")
        if s["status"] not in ("ok", "failed"):
            raise ScriptError(f"{at}.status: {s['status']!r} is not 'ok' or 'failed'")
        if actions is not None and s["action"] and s["action"] not in actions:
            raise ScriptError(f"{at}.action: unknown action {s['action']!r} (known: "
                              f"{', '.join(actions)})")
        tool = s.get("tool")
        if tool is not None and not isinstance(tool, str):
            raise ScriptError(f"{at}.tool: expected a string or null, got {tool!r}")
        for k in ("part1", "part2"):
            if objects is not None and s[k] and s[k] not in objects:
                raise ScriptError(f"{at}.{k}: unknown part {s[k]!r}")
        if s["status"] == "ok" and s["part1"] and s["part1"] == s["part2"]:
            # (a failed step may: the registrar reports the reference recognized as the part)
            raise ScriptError(f"{at}.part2: {s['part2']!r} is part1 too; a part is assembled to "
                              "another (the reference part)")
        if objects is not None and tool and tool not in objects:
            raise ScriptError(f"{at}.tool: unknown tool {tool!r}")
        T = None
        state = s.get("state")
        if s["status"] == "ok":
            if not isinstance(state, dict):
                raise ScriptError(f"{at}.state: a step with status 'ok' needs a state")
            T = _check_T(state.get("T"), f"{at}.state.T")
            if (offset := float(np.linalg.norm(T[:3, 3]))) > MAX_OFFSET_M:
                raise ScriptError(f"{at}.state.T: part1 is {offset:.3g} m from part2; an assembled "
                                  f"part touches its reference, so over {MAX_OFFSET_M:g} m is a "
                                  "unit mistake (T is in metres; D_x_mm… in millimetres)")
            want = state_numbers(T)
            for k in STATE_KEYS:
                v = state.get(k)
                if not _finite(v):
                    raise ScriptError(f"{at}.state.{k}: expected a finite number, got {v!r}")
                tol = 0.01 if k.endswith("_mm") else 0.01
                if abs(v - want[k]) > tol and not (k.endswith("_deg") and
                                                    abs(abs(v - want[k]) - 360) < tol):
                    raise ScriptError(f"{at}.state.{k}: {v} does not match T (T gives "
                                      f"{want[k]}); edit T, or both")
        elif state is not None:
            raise ScriptError(f"{at}.state: a failed step has no state (null)")
        index = s.get("index", i)
        after = steps[-1].index if steps else -1
        if not _is_int(index) or index <= after or index >= 2 ** 31:
            raise ScriptError(f"{at}.index: expected an integer greater than {after} (the "
                              f"step before's), got {index!r}")
        for k in ("t_start_ns", "t_end_ns"):
            if not _is_int(s.get(k, 0)) or not 0 <= s.get(k, 0) < 2 ** 63:
                raise ScriptError(f"{at}.{k}: expected an integer ≥ 0 [ns], got {s.get(k)!r}")
        conf = s.get("confidence", {})
        if not isinstance(conf, dict) or not all(_finite(v) for v in conf.values()):
            raise ScriptError(f"{at}.confidence: expected an object of finite numbers, got "
                              f"{conf!r}")
        amb = s.get("ambiguous", [])
        if not isinstance(amb, list) or not all(isinstance(x, str) for x in amb) \
                or not set(amb) <= {"psi", "theta", "phi"}:
            raise ScriptError(f"{at}.ambiguous: expected a list of 'psi', 'theta', 'phi', got "
                              f"{amb!r}")
        steps.append(SkillStep(index, s["action"], tool, s["part1"],
                               s["part2"], T, s["status"], str(s.get("reason", "")),
                               s.get("t_start_ns", 0), s.get("t_end_ns", 0), dict(conf),
                               list(amb)))
    meta = d.get("meta", {})
    if not isinstance(meta, dict):
        raise ScriptError(f"{where}: 'meta' must be an object, got {type(meta).__name__}")
    return SkillScript(steps, dict(meta))


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _finite(v) -> bool:
    """A JSON number that is a finite float (not a bool; an integer too large for a float is
    not one either)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return False
    try:
        return math.isfinite(float(v))
    except OverflowError:
        return False


def parse_step(step_json: str, where: str = "step") -> SkillStep:
    """One step as the compiler publishes it (``pad.ScriptStep.step_json``), validated like a
    script file's."""
    try:
        d = json.loads(step_json)
    except ValueError as e:
        raise ScriptError(f"{where}: not JSON ({e})") from None
    return parse(json.dumps({"format": FORMAT, "version": VERSION, "steps": [d]}), where).steps[0]


def read(path: str | Path, **vocab) -> SkillScript:
    path = Path(path)
    if path.is_dir():
        raise ScriptError(f"{path}: a folder, not a skill script file")
    if not path.is_file():
        raise ScriptError(f"{path}: no such file")
    try:
        text = path.read_text()
    except UnicodeDecodeError:
        raise ScriptError(f"{path}: not a text (JSON) file") from None
    return parse(text, str(path), **vocab)


def _check_T(T, at: str) -> np.ndarray:
    try:
        A = np.asarray(T, float)
    except (TypeError, ValueError, OverflowError):
        raise ScriptError(f"{at}: not a matrix of numbers") from None
    if A.shape != (4, 4):
        raise ScriptError(f"{at}: expected a 4×4 matrix, got shape {A.shape}")
    if not np.isfinite(A).all():
        raise ScriptError(f"{at}: contains NaN or infinity")
    if not np.allclose(A[3], [0, 0, 0, 1], atol=1e-6):
        raise ScriptError(f"{at}: the last row must be 0 0 0 1, got {A[3].tolist()}")
    R = A[:3, :3]
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    if err > 1e-4 or np.linalg.det(R) < 0:
        raise ScriptError(f"{at}: not a rigid transform (RᵀR differs from I by {err:.2g}, "
                          f"det R = {np.linalg.det(R):.3f})")
    return A


def decision_confidence(confidence: float, high_level_p: float) -> float:
    """A recognized step's action confidence for the script: the high-level HMM's posterior
    when it decided the step (≥ 0), else the share of the step's windows that voted for the
    Bayesian model's action (``pad.RecognizedStep``)."""
    return high_level_p if high_level_p >= 0 else confidence


class ScriptCompiler:
    """Pairs each recognized step with its assembly state into Σ_i (Eq. 5.7); never invents a
    state: a step without one is marked failed with the registrar's (or its own) reason."""

    def __init__(self, meta: dict | None = None):
        self.script = SkillScript([], dict(meta or {}))
        self._steps: dict[int, dict] = {}
        self._states: dict[int, dict] = {}
        self._done: set[int] = set()

    def step(self, index: int, action: str, tool: str, part1: str, part2: str, t_start_ns: int,
             t_end_ns: int, confidence: float) -> SkillStep | None:
        self._steps[index] = dict(action=action, tool=tool or None, part1=part1, part2=part2,
                                  t_start_ns=t_start_ns, t_end_ns=t_end_ns,
                                  confidence=confidence)
        return self._try(index)

    def state(self, index: int, ok: bool, reason: str, S: np.ndarray, fitness: float,
              rmse: float, ambiguous: list[str], part2: str = "") -> SkillStep | None:
        self._states[index] = dict(ok=ok, reason=reason, S=np.asarray(S, float),
                                   fitness=fitness, rmse=rmse, ambiguous=list(ambiguous),
                                   part2=part2)
        return self._try(index)

    def _try(self, i: int) -> SkillStep | None:
        if i in self._done or i not in self._steps or i not in self._states:
            return None
        st, es = self._steps[i], self._states[i]
        offset = float(np.linalg.norm(es["S"][:3, 3])) if es["S"].shape == (4, 4) else 0.0
        ok = es["ok"] and bool(st["action"]) and offset <= MAX_OFFSET_M
        reason = ("" if ok else es["reason"] or (
            "no action was recognized for this step" if not st["action"] else
            f"the registered state puts part1 {offset:.3g} m from part2 (over "
            f"{MAX_OFFSET_M:g} m: not an assembly)"))
        s = SkillStep(i, st["action"], st["tool"], st["part1"], es["part2"] or st["part2"],
                      es["S"] if ok else None, "ok" if ok else "failed", reason,
                      st["t_start_ns"], st["t_end_ns"],
                      {"action": round(st["confidence"], 3),
                       "registration_fitness": round(es["fitness"], 3),
                       "registration_rmse_mm": round(es["rmse"] * 1000, 3)},
                      es["ambiguous"] if ok else [])
        self._done.add(i)
        self.script.steps.append(s)
        self.script.steps.sort(key=lambda x: x.index)
        return s
