"""The online action recognizer: the levels of Fig. 3.2 / 4.5 as one pure state machine.

Per skeleton frame (20 Hz): a feature frame (glove and force accumulated since the previous one),
the low-level window scores of every action HMM and the threshold model, P(ψ_a | λ_j), the
manipulated part and the tool in use from the hand and the object detections, the Bayesian
posterior (Eq. 4.6-4.9, or 3.3-3.4 with one object), and the step segmentation of 5.4.2: an
action starts when the HMMs detect one for ``min_on`` windows in a row and has finished when
they have all been "very small" for ``min_off`` windows in a row; a step over fewer than
``min_windows`` windows (default: one HMM window, 15 frames) is a spurious detection and dropped.
A finished step carries its
decision (the most frequent posterior decision over its windows), part, tool, time span and the
confidences behind them. When the model has a high-level sequence HMM (3.3.4; PAD's states are
the (action, part, tool) triples of assembly steps, trained by ``pad train`` from assembly
routines), each finished step is one forward-filtering step of it (the "Bayesian filtering" of
Fig. 3.9): the step's decision becomes the most probable triple given every step so far, and
the Bayesian model's own decision is kept beside it (``Step.mid_level``).

No bus, no clock: the actor feeds frames in and publishes what comes out.
"""
from __future__ import annotations

import json
import zipfile
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .bayes import PartToolActionModel, class_posterior_among, normalise
from .context import DwellTracker, manipulated_objects
from .features import FEATURES, FEATURES_VERSION, FeatureAssembler
from .hmm import ActionHMMs, ModelFileError
from .sequence import EVIDENCE, VOTES_FROM, SequenceHMM, product_alphabet

MODEL_FORMAT = "pad.RecognizerModel"
MODEL_VERSION = 1
TOOL_REACH_M = 0.15
TOOL_MOVED_M = 0.05
PART_MOVED_M = 0.03


@dataclass
class RecognizerModel:
    """Everything the online recognizer needs, trained offline (``pad train``)."""

    bank: ActionHMMs
    actions: tuple[str, ...]
    parts: tuple[str, ...]
    tools: tuple[str | None, ...]           # None = no tool (N/A)
    p_a_given_pt: np.ndarray                # (P, T, A) P(A | P, T)
    object_classes: tuple[str, ...]         # the object recognizer's classes
    p_decided: np.ndarray                   # (C, C) P(decided | true) of the object recognizer
    side: int = -1
    meta: dict = field(default_factory=dict)
    #: the high-level HMM over (action, part, tool) triples ('' = none), observations every
    #: triple of actions × (parts, '') × (tools, ''); None = no high-level stage
    high_level: SequenceHMM | None = None
    #: the reference part the high level was trained with: a step on it has the part ''
    high_level_reference: str = ""
    #: what the high level is given of a step: "soft", the share of its windows deciding each
    #: action (with the step's part and tool), or "hard", the decided triple alone; B_h was
    #: counted the same way (a model file without the key is "hard", as models before it)
    high_level_evidence: str = "hard"
    #: whose window votes the high level observes, with the step's part and tool: "mid", the
    #: Bayesian model's (Eq. 4.6), or "low", the action HMMs' (a model file without the key is
    #: "mid", as models before it); B_h was counted the same way
    high_level_votes_from: str = "mid"

    def save(self, folder: str | Path) -> Path:
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        self.bank.save(folder / "action_hmms.npz")
        np.savez(folder / "priors.npz", p_a_given_pt=self.p_a_given_pt, p_decided=self.p_decided)
        hl = None
        if self.high_level is not None:
            h = self.high_level
            if list(h.observations) != self.observation_alphabet():
                raise ValueError("the high-level HMM's observations are not this model's "
                                 "alphabet (RecognizerModel.observation_alphabet)")
            np.savez(folder / "high_level.npz", startprob=h.startprob, transmat=h.transmat,
                     emissionprob=h.emissionprob)
            hl = {"states": [list(st) for st in h.states],
                  "reference": self.high_level_reference,
                  "evidence": self.high_level_evidence,
                  "votes_from": self.high_level_votes_from}
        elif (folder / "high_level.npz").exists():
            (folder / "high_level.npz").unlink()
        (folder / "model.json").write_text(json.dumps({
            "format": MODEL_FORMAT, "version": MODEL_VERSION, "actions": list(self.actions),
            "parts": list(self.parts), "tools": list(self.tools),
            "object_classes": list(self.object_classes), "side": self.side,
            "features": list(FEATURES), "feature_version": FEATURES_VERSION, "meta": self.meta,
            "high_level": hl}, indent=1))
        return folder

    @classmethod
    def load(cls, folder: str | Path) -> "RecognizerModel":
        folder = Path(folder)
        head = folder / "model.json"
        if not head.is_file():
            raise ModelFileError(f"{head}: no such model file (train one with `pad train`)")
        try:
            h = json.loads(head.read_text())
        except ValueError as e:     # UnicodeDecodeError among them
            raise ModelFileError(f"{head}: not JSON ({e})") from None
        if not isinstance(h, dict):
            raise ModelFileError(f"{head}: a JSON object expected, got {type(h).__name__}")
        if h.get("format") != MODEL_FORMAT or h.get("version") != MODEL_VERSION:
            raise ModelFileError(f"{head}: format {h.get('format')!r} version "
                                 f"{h.get('version')!r}, expected {MODEL_FORMAT!r} "
                                 f"{MODEL_VERSION}")
        if h.get("features") != list(FEATURES):
            raise ModelFileError(f"{head}: trained on features {h.get('features')} but this PAD "
                                 f"computes {list(FEATURES)}: retrain")
        version = h.get("feature_version", 1)
        if version != FEATURES_VERSION:
            raise ModelFileError(f"{head}: trained on features version {version} but this PAD "
                                 f"computes version {FEATURES_VERSION} (2: the wrist angles as "
                                 "motion): retrain with `pad train`")
        for k, kind in (("actions", list), ("parts", list), ("tools", list),
                        ("object_classes", list), ("side", int)):
            if not isinstance(h.get(k), kind) or isinstance(h.get(k), bool):
                what = "an integer" if kind is int else "a list"
                raise ModelFileError(f"{head}: field {k!r} must be {what}, got {h.get(k)!r}")
        bank = ActionHMMs.load(folder / "action_hmms.npz", expect_features=len(FEATURES))
        if set(bank.actions) != set(h["actions"]):
            raise ModelFileError(f"{folder / 'action_hmms.npz'}: actions {bank.actions} do not "
                                 f"match model.json's {h['actions']}")
        try:
            with np.load(folder / "priors.npz") as z:
                p_apt, p_dec = z["p_a_given_pt"], z["p_decided"]
        except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as e:
            raise ModelFileError(f"{folder / 'priors.npz'}: {str(e) or type(e).__name__}") from None
        want = (len(h["parts"]), len(h["tools"]), len(h["actions"]))
        if p_apt.shape != want:
            raise ModelFileError(f"{folder / 'priors.npz'}: P(A | P, T) has shape "
                                 f"{p_apt.shape}, model.json says {want}")
        model = cls(bank, tuple(h["actions"]), tuple(h["parts"]), tuple(h["tools"]), p_apt,
                    tuple(h["object_classes"]), p_dec, int(h["side"]), h.get("meta", {}))
        if h.get("high_level") is not None:
            (model.high_level, model.high_level_reference, model.high_level_evidence,
             model.high_level_votes_from) = _load_high_level(folder / "high_level.npz",
                                                             h["high_level"], model)
        return model

    def observation_alphabet(self) -> list[tuple[str, str, str]]:
        """The high-level HMM's observations: every (action, part, tool) a step can decide."""
        return product_alphabet(self.actions, self.parts + ("",),
                                tuple(t for t in self.tools if t is not None) + ("",))

    def observation_index(self, triple: tuple[str, str, str]) -> int | None:
        """The high level's observation for a mid-level (action, part, tool) — a step on the
        reference part it was trained with has the part '' — or None outside its alphabet."""
        if self.high_level is None:
            return None
        a, p, t = triple
        return self.high_level.observation_index(
            (a, "" if p == self.high_level_reference else p, t))

    def observed(self, mid: tuple[str, str, str], votes: tuple[float, ...],
                 low_votes: tuple[float, ...] = ()
                 ) -> tuple[tuple[str, str, str], tuple[float, ...]]:
        """The decided triple and the window shares (:attr:`actions` order) the high level
        observes of a step: the Bayesian model's (``mid``, ``votes``), or, for a model whose
        high level observes the low level, the action HMMs' (their most voted action with the
        step's part and tool, ``low_votes``)."""
        if self.high_level_votes_from != "low" or not low_votes:
            return mid, votes
        return (self.actions[int(np.argmax(low_votes))], mid[1], mid[2]), tuple(low_votes)

    def observation(self, mid: tuple[str, str, str], votes: tuple[float, ...] = (),
                    low_votes: tuple[float, ...] = ()):
        """The high level's observation of a step (the level :meth:`observed` says): soft
        evidence over the triples (each action's share of the step's windows with the step's
        part and tool) when the model was trained so and votes are given, else the decided
        triple's index; None when the part or tool is outside the alphabet."""
        if self.high_level is None:
            return None
        decided, shares = self.observed(mid, votes, low_votes)
        idx = self.observation_index(decided)
        if idx is None or self.high_level_evidence != "soft" or not shares:
            return idx
        return self.high_level.soft(self.vote_weights(decided, shares))

    def vote_weights(self, mid: tuple[str, str, str], votes: tuple[float, ...]
                     ) -> dict[tuple[str, str, str], float]:
        """{(action, part, tool): share} of a step — each action its windows voted for, with
        the step's part ('' for the reference) and tool: the soft evidence the high level is
        given (:meth:`observation`) and the held-out counts its B_h is made of."""
        if len(votes) != len(self.actions):
            raise ValueError(f"votes has {len(votes)} shares for {len(self.actions)} actions")
        _, p, t = mid
        p = "" if p == self.high_level_reference else p
        return {(a, p, t): w for a, w in zip(self.actions, votes) if w > 0}


def _load_high_level(path: Path, head, model: RecognizerModel
                     ) -> tuple[SequenceHMM, str, str, str]:
    where = f"{path.parent / 'model.json'}: high_level"
    if not isinstance(head, dict) or not isinstance(head.get("states"), list):
        raise ModelFileError(f"{where} must be null or an object with a 'states' list, got "
                             f"{head!r:.80}")
    ref = head.get("reference", "")
    if not isinstance(ref, str):
        raise ModelFileError(f"{where}.reference must be a part name, got {ref!r}")
    evidence = head.get("evidence", "hard")
    if evidence not in EVIDENCE:
        raise ModelFileError(f"{where}.evidence must be 'soft' or 'hard', got {evidence!r}")
    votes_from = head.get("votes_from", "mid")
    if votes_from not in VOTES_FROM:
        raise ModelFileError(f"{where}.votes_from must be 'low' or 'mid', got {votes_from!r}")
    obs = model.observation_alphabet()
    known = set(obs)
    states = [tuple(st) if isinstance(st, list) and all(isinstance(x, str) for x in st)
              else repr(st) for st in head["states"]]
    bad = [st for st in states if not isinstance(st, tuple) or st not in known]
    if not states or bad:
        raise ModelFileError(f"{where}.states must be (action, part, tool) triples of the "
                             f"model's actions, parts and tools; got {bad[:3] or 'none'}")
    if len(set(states)) != len(states):
        raise ModelFileError(f"{where}.states lists a triple twice")
    try:
        with np.load(path) as z:
            arrays = {k: np.asarray(z[k], float) for k in ("startprob", "transmat",
                                                           "emissionprob")}
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as e:
        raise ModelFileError(f"{path}: not a readable .npz ({str(e) or type(e).__name__})") from None
    n, k = len(states), len(obs)
    for key, shape in (("startprob", (n,)), ("transmat", (n, n)), ("emissionprob", (n, k))):
        a = arrays[key]
        if a.shape != shape:
            raise ModelFileError(f"{path}: {key} has shape {a.shape}, the model's "
                                 f"{n} states and {k} observations need {shape}")
        rows = a.reshape(-1, shape[-1]).sum(1)
        if not np.all(np.isfinite(a)) or (a < 0).any() or not np.allclose(rows, 1.0,
                                                                          atol=1e-6):
            raise ModelFileError(f"{path}: {key} rows must be non-negative finite "
                                 "probabilities summing to 1")
    if not (arrays["emissionprob"] > 0).any(0).all():
        raise ModelFileError(f"{path}: emissionprob gives an observation no state emits")
    hmm = SequenceHMM(states, obs)
    hmm.startprob, hmm.transmat, hmm.emissionprob = (arrays["startprob"], arrays["transmat"],
                                                     arrays["emissionprob"])
    return hmm, ref, evidence, votes_from


@dataclass
class FrameOutput:
    """What one skeleton frame produced (``None`` fields before the first full window)."""

    t_ns: int
    loglik: np.ndarray | None = None          # (M,) action HMMs, then the threshold model
    likelihood: np.ndarray | None = None      # (A,) P(ψ_a | λ_j) in model.actions order
    detected: bool = False
    posterior: np.ndarray | None = None       # (A,) Bayesian P(A | ψ_a, ψ_p, ψ_t)
    part: str = ""
    tool: str = ""
    step: "Step | None" = None                # a step that has just finished


@dataclass(frozen=True)
class Step:
    """A recognized step: the action with its part and tool, and what the decision rests on."""

    index: int
    action: str                 # "" when the level below could not decide
    part: str
    tool: str                   # "" = N/A
    t_start_ns: int
    t_end_ns: int
    windows: int
    low_level: str              # the HMMs' own most frequent decision
    confidence: float           # share of the step's windows that voted for mid_level's action
    posterior: tuple[float, ...]  # mean Bayesian posterior over the step, model.actions order
    mid_level: tuple[str, str, str] = ("", "", "")   # the Bayesian model's (action, part, tool)
    high_level_p: float = -1.0  # P(decided triple | the steps so far); −1: no high-level stage
    votes: tuple[float, ...] = ()   # share of the windows deciding each action (model.actions)
    low_votes: tuple[float, ...] = ()   # the same for the action HMMs' own decisions


class OnlineActionRecognizer:
    """Feed sensor frames in time order; :meth:`skeleton` returns a :class:`FrameOutput`."""

    def __init__(self, model: RecognizerModel, T_world_kinect: np.ndarray, min_on: int = 5,
                 min_off: int = 10, reference: str = "", high_level: bool = True,
                 min_windows: int | None = None):
        """``reference``: the part the assembly is built on (P2 of Eq. 5.7, the red board of
        Table 5.4), when known: a step's part P1 is the part put on it, never the reference
        itself, so the reference is not a candidate for the manipulated part.
        ``high_level``: filter the steps through the model's high-level HMM, if it has one.
        ``min_windows``: the fewest windows a step is decided over (None: the HMMs' window
        length — a step that does not fill one window of its own is not an action; measured
        on 8 held-out assembly routines of subject 1 without this rule (an ad-hoc count, no
        command prints it), the spurious ones last 1–3 windows and the real ones 41 or more)."""
        self.model = model
        self.sequence = model.high_level if high_level else None
        self._p_high: np.ndarray | None = None
        if reference and reference not in model.parts:
            raise ValueError(f"reference {reference!r} is not one of the model's parts "
                             f"({', '.join(model.parts)})")
        self.reference = reference
        self.T = np.asarray(T_world_kinect, float)
        if self.T.shape != (4, 4):
            raise ValueError(f"T_world_kinect must be 4×4, got {self.T.shape}")
        self.features = FeatureAssembler(model.side)
        self.scorer = model.bank.online()
        self.cols = [model.bank.actions.index(a) for a in model.actions]
        self.prior = PartToolActionModel(model.actions, model.parts, model.tools)
        self.prior.table = model.p_a_given_pt
        self.min_on, self.min_off = min_on, min_off
        self.min_windows = model.bank.window if min_windows is None else int(min_windows)
        if self.min_windows < 1:
            raise ValueError(f"min_windows must be ≥ 1, got {min_windows}")
        self._objects: dict[str, tuple] = {}   # label → (previous, now, class, first seen)
        self._part_tracker = DwellTracker()
        self._scan = 0
        self._home: dict[str, np.ndarray] = {}   # class → where it was first seen
        self._seen: dict[str, list[int]] = {}    # label → the scans it was detected in
        self._on = self._off = 0
        # (window start [ns], posterior, part, tool, frame time [ns], low-level decision)
        self._current: list[tuple[int, np.ndarray, str, str, int, str]] | None = None
        self._t_hist: list[int] = []
        self._steps = 0
        self._last_t = -1

    # --- inputs ----------------------------------------------------------------------------------
    def glove(self, angles: np.ndarray) -> None:
        self.features.add_glove(angles)

    def force(self, force: np.ndarray, valid: np.ndarray) -> None:
        self.features.add_force(force, valid)

    def objects(self, labels: list[str], classes: list[str], positions: np.ndarray) -> None:
        """Object detections (world frame): ``labels`` identify instances across scans (the
        recognizer's track ids), ``classes`` what each was recognized as."""
        self._scan += 1
        for lab, cls, p in zip(labels, classes, np.asarray(positions, float)):
            self._seen.setdefault(lab, []).append(self._scan)
            seen = self._objects.get(lab)
            # an object's place is where its class was first seen (a tool detected in the hand
            # starts a new track, but it has still left its place)
            home = self._home.setdefault(cls, p.copy())
            origin = seen[3] if seen else home
            prev = seen[1] if seen else p.copy()
            # (previous scan, this scan, class, where it was first seen)
            self._objects[lab] = (prev, p.copy(), cls, origin)

    def skeleton(self, joints_cam: np.ndarray, arm_angles: np.ndarray, t_ns: int) -> FrameOutput:
        if t_ns <= self._last_t:
            raise ValueError(f"skeleton frame at t={t_ns} ns is not after the previous one "
                             f"({self._last_t} ns)")
        joints_cam = np.asarray(joints_cam, float)
        if joints_cam.shape != (20, 3) or not np.isfinite(joints_cam).all():
            raise ValueError("skeleton joints must be a finite (20, 3) array")
        self._last_t = t_ns
        x = self.features.frame(joints_cam, arm_angles)
        hand_cam = joints_cam[7 if self.model.side == -1 else 11]
        hand = self.T[:3, :3] @ hand_cam + self.T[:3, 3]
        self._t_hist.append(t_ns)
        if len(self._t_hist) > self.model.bank.window:
            self._t_hist.pop(0)
        out = FrameOutput(t_ns)
        s = self.scorer.push(x)
        if s is None:
            return out
        bank = self.model.bank
        out.loglik = s
        out.likelihood = bank.likelihoods(s)[self.cols]
        out.detected = bool(bank.detected(s))
        p_part, p_tool, out.part, out.tool = self._context(hand)
        out.posterior = normalise(out.likelihood * self.prior.prior(p_part, p_tool))
        low = self.model.actions[int(out.likelihood.argmax())]
        out.step = self._segment(out, low)
        return out

    # --- context ---------------------------------------------------------------------------------
    def _context(self, hand: np.ndarray):
        m = self.model
        p_part = np.full(len(m.parts), 1.0 / len(m.parts))
        p_tool = np.zeros(len(m.tools))
        p_tool[m.tools.index(None)] = 1.0
        part = tool = ""
        if not self._objects:
            return p_part, p_tool, part, tool
        labels = list(self._objects)
        # the reach and carry rules look at the objects of the latest scan only: an old track
        # (a tool seen in the hand at the work area, then back home as a new track) is history,
        # and the vanished rule below is what speaks for objects no longer seen
        here = {lab for lab in labels if self._seen.get(lab, [0])[-1] == self._scan}
        gone = self._vanished(labels)
        kinds = {"part": [k for k, lab in enumerate(labels)
                          if self._objects[lab][2] in m.parts
                          and self._objects[lab][2] != self.reference],
                 "tool": [k for k, lab in enumerate(labels)
                          if self._objects[lab][2] in m.tools]}
        # (the lists keep every track, so the dwell tracker's indices stay put; a stale one is
        # moved out of reach)
        far = np.full(3, 1e6)
        stale = [lab not in here and lab not in gone for lab in labels]
        now = np.stack([far if x else self._objects[lab][1] for lab, x in zip(labels, stale)])
        first = np.stack([far if x else self._objects[lab][0] for lab, x in zip(labels, stale)])
        origin = np.stack([self._objects[lab][3] for lab in labels])
        if kinds["part"]:
            idx = kinds["part"]
            # a part that moved between the last two scans and is at the hand is being carried;
            # otherwise the part under the hand (held through the step by the dwell rule)
            objs, hands = np.stack([first[idx], now[idx]]), np.stack([hand, hand])
            k = manipulated_objects(hands, objs, reach=TOOL_REACH_M, moved=PART_MOVED_M)[1]
            if k < 0:   # or one that has just vanished from where it lay: picked up
                v = [j for j, i in enumerate(idx) if gone.get(labels[i], 99) <= 2]
                if v:
                    k = min(v, key=lambda j: gone[labels[idx[j]]])
                    self._part_tracker.reset(k)
            if k < 0:
                k = self._part_tracker.update(hand, now[idx])
            else:
                self._part_tracker.reset(k)
            if k >= 0:
                part = self._objects[labels[idx[k]]][2]
                p_part = self._class_posterior(part, m.parts)
        if kinds["tool"]:   # a tool within reach of the hand that has left its place
            idx = kinds["tool"]
            objs = np.stack([origin[idx], now[idx]])
            hands = np.stack([hand, hand])
            k = manipulated_objects(hands, objs, reach=TOOL_REACH_M, moved=TOOL_MOVED_M)[1]
            if k < 0:   # the recognizer sees objects on the table: a tool in the hand has vanished
                v = [j for j, i in enumerate(idx) if labels[i] in gone]
                if v:
                    k = min(v, key=lambda j: (gone[labels[idx[j]]],
                                              float(np.linalg.norm(now[idx[j]] - hand))))
            if k >= 0:
                tool = self._objects[labels[idx[k]]][2]
                p_tool = np.zeros(len(m.tools))
                p_tool[:-1] = self._class_posterior(tool, m.tools[:-1])
        return p_part, p_tool, part, tool

    def _vanished(self, labels) -> dict[str, int]:
        """Objects seen on the table in at least two scans, or in the first scan of the session
        (the table as the demonstration starts, before anything was moved), and missing from the
        latest: label → scans since last seen (1 = missing from the latest scan only). The
        recognizer finds objects resting on the table, so a tool in the hand or a part being
        carried vanishes (3.4.2: "the objects are recognized when they are put on the table").
        One sighting elsewhere is not enough (a one-off false detection would "vanish"); but a
        part picked up right after the first scan is seen only once when scans are seconds
        apart (the objects actor scans every 2 s)."""
        out = {}
        present = {self._objects[lab][2] for lab in labels
                   if self._seen.get(lab, [0])[-1] == self._scan}
        for lab in labels:
            s = self._seen.get(lab, [])
            # back on the table (seen again, perhaps as a new track): no longer in the hand
            if ((len(s) >= 2 or s[0] == 1) and s[-1] < self._scan
                    and self._objects[lab][2] not in present):
                out[lab] = self._scan - s[-1]
        return out

    def _class_posterior(self, decided: str, among) -> np.ndarray:
        m = self.model
        if decided not in m.object_classes:
            return np.full(len(among), 1.0 / len(among))
        return class_posterior_among(m.object_classes.index(decided), m.p_decided,
                                     m.object_classes, among, floor=1e-9)

    # --- segmentation (5.4.2) --------------------------------------------------------------------
    def _segment(self, out: FrameOutput, low: str) -> Step | None:
        t_window_start = self._t_hist[0]
        if out.detected:
            self._on += 1
            self._off = 0
            if self._current is None and self._on >= self.min_on:
                self._current = []
            if self._current is not None:
                self._current.append((t_window_start, out.posterior, out.part, out.tool,
                                      out.t_ns, low))
            return None
        self._on = 0
        if self._current is None:
            return None
        self._off += 1
        if self._off < self.min_off:
            return None
        return self._close()

    def flush(self) -> Step | None:
        """End of the demonstration: close a step that is still open. The high level starts
        the next demonstration afresh (from π_h)."""
        step = self._close() if self._current else None
        self._p_high = None
        return step

    def _close(self) -> Step | None:
        cur, self._current, self._off = self._current, None, 0
        if not cur or len(cur) < self.min_windows:
            return None
        A = self.model.actions
        votes = Counter(A[int(p.argmax())] for _, p, _, _, _, _ in cur)
        action, n = votes.most_common(1)[0]
        part = Counter(c[2] for c in cur if c[2]).most_common(1)
        # a tool seen in use through a quarter of the step is the step's tool (the context lags
        # the motion by up to one object scan)
        tools = Counter(c[3] for c in cur if c[3])
        tool = tools.most_common(1)[0][0] if tools and tools.most_common(1)[0][1] >= 0.25 * len(
            cur) else ""
        low_count = Counter(c[5] for c in cur)
        low = low_count.most_common(1)[0][0]
        mean_post = np.mean([c[1] for c in cur], 0)
        mid = (action, part[0][0] if part else "", tool)
        shares = tuple(round(votes[a] / len(cur), 4) for a in A)
        low_shares = tuple(round(low_count[a] / len(cur), 4) for a in A)
        final, p_final = self._high_level(mid, shares, low_shares)
        step = Step(self._steps, final[0], final[1], final[2], cur[0][0], cur[-1][4],
                    len(cur), low, round(n / len(cur), 3),
                    tuple(round(float(v), 4) for v in mean_post), mid, p_final, shares,
                    low_shares)
        self._steps += 1
        return step

    # --- the high level (3.3.4) ------------------------------------------------------------------
    def _high_level(self, mid: tuple[str, str, str], votes: tuple[float, ...] = (),
                    low_votes: tuple[float, ...] = ()) -> tuple[tuple[str, str, str], float]:
        """One forward-filtering step of the high-level HMM with the step as the observation
        (:meth:`RecognizerModel.observation`: its window votes, or the decided triple): the
        most probable state and its posterior (the mid level's triple and −1 when there is no
        stage)."""
        if self.sequence is None:
            return mid, -1.0
        o = self.model.observation(mid, votes, low_votes)
        if o is None:    # a part or tool the alphabet lacks: not a step it can filter
            return mid, -1.0
        self._p_high = self.sequence.step(self._p_high, o)
        k = int(self._p_high.argmax())
        return tuple(self.sequence.states[k]), round(float(self._p_high[k]), 4)
