"""Action recognition evaluations: ``pad eval breakfast | fine | pad-actions``.

Protocol (3.4.1, 4.4.1, 5.4.2): the models are trained on subject 1 and tested on the others
(or on subjects generated from a seed no test has seen). Subject 1 performs the training sessions
twice: the first recording trains the HMMs and counts P(A | O) / P(A | P, T) and the high-level
transitions; the second ("held-out training data") measures the mid-level's confusion, which is
the high-level HMM's emission matrix B_h (3.3.4).

Each test session is a continuous stream — reaching, carrying, idling between the actions — scored
window by window (15 frames, step 1) as online recognition does; an execution's decision at each
level is the most frequent decision over the windows that lie inside it, or "not detected" when
fewer than half of them are detected. The object context comes from the hand: the object nearest
the acting hand is the manipulated one (3.4.1), a tool within reach of the hand is the tool in use;
what the object recognizer makes of it — a class, or "not detected" — is drawn from its measured
confusion matrix (``pad eval objects``), once per execution, and a class turned into P(O | ψ_o) by
Bayes' rule on that same matrix (:class:`ObjectContext`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from pad.core import bayes, fusion
from pad.core.anthropometry import Subject, subject_set
from pad.core.features import FEATURES, GROUPS, feature_indices
from pad.core.hmm import ActionHMMs
from pad.core.sequence import (SequenceHMM, adapted_posteriors, alike_blind,
                               check_observation_kind, product_alphabet)
from pad.sims import actions as A
from pad.sims import catalog
from pad.sims import scenario as sc

from . import report
from .recordings import Recording, record_many

TOOL_REACH_M = 0.15        # a tool this close to the hand ...
TOOL_MOVED_M = 0.05        # ... and this far from where it lay on the table is in use
TOOL_IN_USE = {"reach": TOOL_REACH_M, "moved": TOOL_MOVED_M}   # :func:`nearest`'s rule for it
FEATURE_THRESHOLD = 0.10   # ρ_ij over this keeps feature i for action j (Eq. 4.3)
CANDIDATES = ("arm", "fingers", "force")   # feature-level fusion chooses among these features


@dataclass
class Setup:
    """What an evaluation runs: the scenario, its actions, subjects and sizes."""

    scenario: str
    actions: tuple[str, ...]
    train_subject: Subject
    test_subjects: tuple[Subject, ...]
    train_repeats: int
    test_repeats: int
    seed: int
    emission: str = "categorical"
    progress: Callable[[str], None] = field(default=lambda s: None)


# --- data --------------------------------------------------------------------------------------

def _record(setup: Setup) -> tuple[Recording, Recording, list[Recording]]:
    jobs = [(setup.scenario, setup.train_subject, setup.train_repeats,
             sc.session_seed(setup.seed, role)) for role in ("train", "held")]
    jobs += [(setup.scenario, s, setup.test_repeats, sc.session_seed(setup.seed, "test", i))
             for i, s in enumerate(setup.test_subjects)]
    recs = record_many(jobs, progress=lambda d, n: setup.progress(
        f"simulating sessions {d}/{n}"))
    return recs[0], recs[1], recs[2:]


def training_segments(rec: Recording, actions: tuple[str, ...]) -> dict[str, list[np.ndarray]]:
    return {a: [rec.X[s.f0:s.f1] for s in rec.segments if s.action == a] for a in actions
            if any(s.action == a for s in rec.segments)}


def background_segments(rec: Recording) -> list[np.ndarray]:
    """The stretches of a recording between its actions (reaching, carrying, idling)."""
    inside = np.zeros(len(rec.X), bool)
    for s in rec.segments:
        inside[s.f0:s.f1] = True
    edges = np.flatnonzero(np.diff(np.r_[0, (~inside).astype(int), 0]))
    return [rec.X[a:b] for a, b in zip(edges[::2], edges[1::2])]


def _window_range(seg, W: int) -> slice:
    return slice(seg.f0, max(seg.f0, seg.f1 - W + 1))


def segment_vote(decisions: np.ndarray, detected: np.ndarray, seg, W: int) -> int:
    """An execution's decision: the most frequent among its detected windows, −1 (not detected)
    when fewer than half of its windows are detected."""
    sl = _window_range(seg, W)
    d, det = decisions[sl], detected[sl]
    if len(d) == 0 or det.sum() < 0.5 * len(d):
        return -1
    return int(np.bincount(d[det]).argmax())


# --- object context ----------------------------------------------------------------------------

class ObjectContext:
    """The object recognizer as the evaluations see it: for the object by the hand, a decided
    class or "not detected" drawn from its measured confusion matrix (rows true, columns
    decided, a last "not detected" column if measured), and P(O | ψ_o) by Bayes' rule on the
    decided columns, as the live recognizer's ``p_decided``. ``misses=False`` never draws
    "not detected" (a recognizer that always finds what is by the hand, an upper bound), with
    the draws the evaluations made before session 21."""

    MISSED = -1   # what :meth:`decide` returns when the recognizer did not detect the object

    def __init__(self, classes: list[str], confusion: np.ndarray, misses: bool = True):
        self.classes = list(classes)
        C = np.asarray(confusion, float)
        n = len(classes)
        # half a pseudo-count per row, spread over the classes: with a few scenes per object a
        # fixed 0.5 per cell would swamp the measured counts (6 right of 6 would read as 0.43)
        alpha = 0.5 / n
        self.p_decided = bayes.confusion_to_likelihood(C[:, :n], alpha=alpha)
        self.misses = bool(misses and C.shape[1] > n)
        # (n, n + 1) P(decided | true) with "not detected" last: what one look at the object gives
        self.p_seen = (bayes.confusion_to_likelihood(C[:, :n + 1], alpha=alpha) if self.misses
                       else np.hstack([self.p_decided, np.zeros((n, 1))]))

    def decide(self, true: str, rng: np.random.Generator) -> int:
        """The decided class's index, or :attr:`MISSED`; one draw of ``rng`` either way (with
        ``misses=False`` the same draw as before the "not detected" column was drawn)."""
        if true not in self.classes:
            raise ValueError(f"object {true!r} is not in the object recognizer's classes "
                             f"({', '.join(self.classes)})")
        k = int(rng.choice(len(self.classes) + 1, p=self.p_seen[self.classes.index(true)]))
        return self.MISSED if k == len(self.classes) else k

    def posterior(self, decided: int, among: list[str]) -> np.ndarray:
        """P(O | ψ_o) over ``among`` (a subset of the classes, in that order) of a decided class;
        for :attr:`MISSED`, uniform (nothing was seen by the hand, as the live recognizer's
        context without a detection)."""
        if decided == self.MISSED:
            return np.full(len(among), 1.0 / len(among))
        return bayes.class_posterior_among(decided, self.p_decided, self.classes, among)

    def decided_among(self, decided: int, among: list[str]) -> int:
        """Index in ``among`` of the decided class; −1 if missed or not one of ``among`` (a part
        taken for a tool is no part)."""
        if decided == self.MISSED or self.classes[decided] not in among:
            return -1
        return among.index(self.classes[decided])


def nearest(rec: Recording, kind: str, reach: float | None = None,
            moved: float | None = None) -> np.ndarray:
    """(T,) index into ``rec.objects`` of the manipulated object of ``kind`` at each frame (−1 if
    none): the object under the hand (nearest in the table plane, as the hand works above it),
    held while the hand is away (carrying a cup to the mouth) — :func:`pad.core.context.
    manipulated_objects`. With ``reach``, only an object within that 3-D distance [m] (a tool in
    the hand), and with ``moved`` only one at least that far from where it lay at the start (a tool
    in use has left its place on the table)."""
    cand = [i for i, o in enumerate(rec.objects) if catalog.get(o).kind == kind]
    if not cand:
        return np.full(len(rec.X), -1)
    from pad.core.context import manipulated_objects

    k = manipulated_objects(rec.hand, rec.obj_pos[:, cand], reach=reach, moved=moved)
    return np.where(k >= 0, np.asarray(cand)[np.maximum(k, 0)], -1)


def _context_per_window(rec: Recording, kind: str, ctx: ObjectContext, among: list[str],
                        rng: np.random.Generator, W: int, reach: float | None = None,
                        moved: float | None = None, near: np.ndarray | None = None
                        ) -> tuple[np.ndarray, np.ndarray]:
    """The object context of each window, at its last frame, of the object of ``kind`` by the
    hand: (N windows, len(among) [+1 for N/A]) P(O | ψ_o), and (N,) the decided class's index
    in ``among`` (−1: nothing by the hand, or not detected). Each object instance's class is
    drawn once per execution (an instance outside executions keeps its decision from the last
    one). With ``reach`` (a tool in the hand), nothing by the hand or a tool not seen as one is
    the N/A column, as the live recognizer reads a tool it does not see; a part or object not
    seen as one is a uniform P(O | ψ_o). ``near``: :func:`nearest`'s (T,) answer with the same
    rule, if the caller has it already."""
    if near is None:
        near = nearest(rec, kind, reach, moved)
    N = max(len(rec.X) - W + 1, 0)
    na = reach is not None
    out = np.zeros((N, len(among) + na))
    dec = np.full(N, -1)
    decided: dict[int, int] = {}
    bounds = sorted((s.f0, s.f1) for s in rec.segments)
    b = 0
    for n in range(N):
        t = n + W - 1
        while b < len(bounds) and t >= bounds[b][0]:
            decided = {}          # a new execution: the recognizer looks again
            b += 1
        i = near[t]
        if i >= 0 and i not in decided:
            decided[i] = ctx.decide(rec.objects[i], rng)
        # the decided class among ``among``: −1 if nothing is by the hand, or it was missed or
        # taken for an object of another kind (a tool for a part), which the live recognizer
        # does not read as one of this kind
        dec[n] = -1 if i < 0 else ctx.decided_among(decided[i], among)
        if dec[n] >= 0:
            out[n, :len(among)] = ctx.posterior(decided[i], among)
        elif na:
            out[n, -1] = 1.0                                   # no tool in use
        else:
            out[n] = 1.0 / len(among)                          # no part or object seen
    return out, dec


# --- levels ------------------------------------------------------------------------------------

def fit_bank(rec: Recording, setup: Setup, features, name: str) -> ActionHMMs:
    setup.progress(f"training {name} HMMs")
    return ActionHMMs(features=features, emission=setup.emission, seed=setup.seed).fit(
        training_segments(rec, setup.actions), background_segments(rec))


def window_level(bank: ActionHMMs, rec: Recording) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(scores, likelihoods P(ψ_a | λ_j), detected) of every window; columns in
    ``bank.actions`` order."""
    S = bank.score_windows(rec.X)
    return S, bank.likelihoods(S), bank.detected(S)


def _align(bank_actions: tuple[str, ...], actions: tuple[str, ...]) -> list[int]:
    return [bank_actions.index(a) for a in actions]


def _score_segments(recs: list[Recording], actions, per_rec: Callable[[Recording], tuple],
                    W: int) -> tuple[dict, dict[str, float]]:
    """Confusion over all test executions + per-subject accuracy, for one level.
    ``per_rec(rec)`` → (decision (N,), detected (N,)) with decisions indexing ``actions``."""
    truth, dec, by_subject = [], [], {}
    for rec in recs:
        d, det = per_rec(rec)
        t_s, d_s = [], []
        for s in rec.segments:
            t_s.append(actions.index(s.action))
            d_s.append(segment_vote(d, det, s, W))
        truth += t_s
        dec += d_s
        ok = np.mean(np.asarray(t_s) == np.asarray(d_s)) if t_s else np.nan
        by_subject.setdefault(rec.subject, []).append(ok)
    table = report.summary(report.confusion(truth, dec, len(actions)), actions)
    return table, {s: round(float(np.mean(v)), 3) for s, v in by_subject.items()}


NO_PAIR = ("", "")   # "not detected" (or detected with no object under the hand)


def execution_pairs(decided: np.ndarray, detected: np.ndarray, obj_dec: np.ndarray, segments,
                    object_names, actions, W: int) -> list[tuple[tuple | None, dict]]:
    """What the high level observes of each execution (segment): the (action, object) decision
    (None = not detected) and the share of its detected windows that decided each pair, the
    object being the class the object recognizer most often gave the object under the hand (the
    soft evidence), or '' when it gave none (missed), as the live recognizer's step without a
    part. ``decided`` (N,) the per-window action decisions of the observed level, ``obj_dec``
    (N,) the index into ``object_names`` of the decided class of the object under the hand at
    each window (−1 none). A pair the training never saw (fill on the cup) is a detection all
    the same: it stays an observation for the high level to correct, not a "not detected"."""
    out = []
    for s in segments:
        a = segment_vote(decided, detected, s, W)
        sl = _window_range(s, W)
        seen = obj_dec[sl][obj_dec[sl] >= 0]
        if a < 0:   # not detected: no pair
            out.append((None, {NO_PAIR: 1.0}))
            continue
        obj = object_names[int(np.bincount(seen).argmax())] if len(seen) else ""
        votes = np.bincount(decided[sl][detected[sl]], minlength=len(actions))
        out.append(((actions[a], obj), {(actions[j], obj): v / votes.sum()
                                        for j, v in enumerate(votes) if v}))
    return out


# --- ch. 3: breakfast --------------------------------------------------------------------------

#: the high level deciding each execution once the next one is in (SequenceHMM.fixed_lag, lag 1)
LAG1 = "high-level HMM, one step late (fixed-lag)"


def evaluate_breakfast(object_context: ObjectContext, train_repeats: int = 6,
                       test_repeats: int = 3, test_subjects: str = "breakfast:2,3,4",
                       seed: int = 0, emission: str = "categorical",
                       progress: Callable[[str], None] = lambda s: None,
                       evidence: str = "soft", votes_from: str = "low") -> dict:
    """Tables 3.3–3.5 and Fig. 3.14: low-level HMMs on the arm → Bayesian object/action model
    → high-level sequence HMM; right arm only (3.4.1). The high level is scored three ways on
    the same executions: filtered online (Table 3.5's "Bayesian filtering", Fig. 3.9), one step
    late (fixed-lag smoothing, :data:`LAG1`) and Viterbi over the finished session.
    ``evidence``: what the high level is given of each execution — ``soft``, the share of its
    windows deciding each pair (:meth:`pad.core.sequence.SequenceHMM.evidence`), or ``hard``,
    the majority decision only.
    ``votes_from``: whose window decisions those are, paired with the object under the hand —
    ``low``, the low-level HMMs', or ``mid``, the Bayesian model's (the dissertation's
    "decision from the Bayesian network"). The high level's states are action(object) pairs
    whose transitions and object emissions already carry what Eq. 3.3 adds per window,
    P(A | O) P(O | ψ_o); given the Bayesian model's decisions it counts that prior twice, and
    where the prior outweighs a window's likelihood (pours and stirs on the bowl both called
    "eat") the low level's evidence never reaches it (docs/HISTORY.md, session 14)."""
    check_observation_kind(evidence, votes_from)
    setup = Setup("breakfast", tuple(A.BREAKFAST_ACTIONS), subject_set("breakfast:1")[0],
                  subject_set(test_subjects), train_repeats, test_repeats, seed, emission,
                  progress)
    train, held, tests = _record(setup)
    acts = setup.actions
    objects = [o for o, c in catalog.CATALOG.items() if c.kind == "breakfast"]
    bank = fit_bank(train, setup, feature_indices(("arm",)), "arm")
    bank.calibrate_temperature(training_segments(held, acts))
    W = bank.window
    cols = _align(bank.actions, acts)
    train_pairs = [(s.action, s.target) for s in train.segments]
    om, pairs = breakfast_states(train_pairs, acts, objects)
    rng = np.random.default_rng([seed, 3])

    def levels(rec: Recording):
        _, L, det = window_level(bank, rec)
        L = L[:, cols]
        p_o, obj_dec = _context_per_window(rec, "breakfast", object_context, objects, rng, W)
        return L, om.posterior(L, p_o), det, obj_dec

    def observed_pairs(rec, L, post, det, obj_dec) -> list[tuple[tuple | None, dict]]:
        decided = (L if votes_from == "low" else post).argmax(1)
        return execution_pairs(decided, det, obj_dec, rec.segments, objects, acts, W)

    def observation(hh: SequenceHMM, hard: tuple | None, votes: dict):
        return hh.soft(votes) if evidence == "soft" else hh.observation_index(hard or NO_PAIR)

    # high-level HMM: transitions from the training routine, emissions from held-out data;
    # its states are the pairs the training saw, its observations every pair a level can
    # decide, and "not detected" (("", "")). B_h factored, P(action | pair) ·
    # P(object | pair), as PAD's online high level (31 cells a row smoothed at 0.5 put 15.5
    # pseudo-counts in each); with soft evidence each held-out execution counts its window
    # shares, with hard evidence its decision
    hh = SequenceHMM(pairs, product_alphabet(acts + ("",), tuple(objects) + ("",)))
    hh.fit_transitions([[p for p in train_pairs if p in pairs]])
    held_obs = [(s, o) for s, o in zip(held.segments, observed_pairs(held, *levels(held)))
                if (s.action, s.target) in pairs]
    if evidence == "soft":
        hh.fit_factored_emissions([((s.action, s.target), o, w) for s, (_, votes) in held_obs
                                   for o, w in votes.items()])
    else:
        hh.fit_factored_emissions([((s.action, s.target), hard or NO_PAIR)
                                   for s, (hard, _) in held_obs])

    cache = {id(r): levels(r) for r in tests}
    progress("scoring the test sessions")
    low, low_s = _score_segments(tests, acts, lambda r: (cache[id(r)][0].argmax(1),
                                                         cache[id(r)][2]), W)
    mid, mid_s = _score_segments(tests, acts, lambda r: (cache[id(r)][1].argmax(1),
                                                         cache[id(r)][2]), W)
    truth, dec, high_s = [], {"online": [], "lag1": [], "viterbi": []}, {}
    sources = online_error_sources([], [], [], [])
    pooled = {"online": [], "lag1": []}
    adapted = {"online": [], "lag1": []}
    for r in tests:
        seen = observed_pairs(r, *cache[id(r)])
        obs = [hard for hard, _ in seen]

        def actions_of(post) -> list[int]:
            # each execution's action from a high level's posteriors (−1: not detected)
            return [acts.index(pairs[int(p.argmax())][0]) if o is not None else -1
                    for p, o in zip(post, obs)]

        o_idx = [observation(hh, hard, votes) for hard, votes in seen]
        t = [acts.index(s.action) for s in r.segments]
        truth += t
        if evidence == "soft":
            # the same high level with the alike actions' votes at one object pooled: what
            # the split of the low level's votes among them adds online, or costs
            q = [hh.soft(pool_alike(votes, ALIKE_ACTIONS)) for _, votes in seen]
            pooled["online"] += actions_of(hh.filter(q))
            pooled["lag1"] += actions_of(hh.fixed_lag(q, 1))
        # the same high level with B_h's action component adapted online to this subject (one
        # test recording is one subject's sessions), from the executions so far
        post = adapted_posteriors(hh, o_idx, component=0, weight=1.0, lags=(0, 1))
        adapted["online"] += actions_of(post[0])
        adapted["lag1"] += actions_of(post[1])
        # online: each execution's decision from the executions so far (Fig. 3.9); one step
        # late: from those and the next one (fixed-lag smoothing); offline: the most likely
        # sequence of the finished session (an unseen execution stays unseen)
        states = {"online": [int(p.argmax()) for p in hh.filter(o_idx)],
                  "lag1": [int(p.argmax()) for p in hh.fixed_lag(o_idx, 1)],
                  "viterbi": hh.viterbi(o_idx)}
        for how, st in states.items():
            d = [acts.index(pairs[k][0]) if o is not None else -1 for k, o in zip(st, obs)]
            dec[how] += d
            high_s.setdefault(r.subject, {}).setdefault(how, []).append(
                np.mean(np.asarray(t) == np.asarray(d)))
        wrong = [o is not None and o[1] != s.target for o, s in zip(obs, r.segments)]
        for k, v in online_error_sources(t, dec["online"][-len(t):], dec["lag1"][-len(t):],
                                         wrong).items():
            sources[k] += v
    high = {how: report.summary(report.confusion(truth, d, len(acts)), acts)
            for how, d in dec.items()}
    per_subject = {s: {"low-level HMMs": low_s[s], "Bayesian model": mid_s[s],
                       "high-level HMM": round(float(np.mean(high_s[s]["online"])), 3),
                       LAG1: round(float(np.mean(high_s[s]["lag1"])), 3),
                       "high-level HMM, Viterbi": round(float(np.mean(high_s[s]["viterbi"])), 3)}
                   for s in low_s}
    return {"evaluation": "breakfast", "train_subject": setup.train_subject.id,
            "test_subjects": [s.id for s in setup.test_subjects], "seed": seed,
            "emission": emission, "window": W, "object_misses_drawn": object_context.misses,
            "high_level_evidence": evidence,
            "high_level_votes_from": votes_from,
            # P(ψ_a | λ_j)'s softmax temperature, fitted on the held-out session
            "low_level_temperature": round(float(bank.temperature), 3),
            "levels": {"low-level HMMs (Table 3.3)": low, "Bayesian model (Table 3.4)": mid,
                       "high-level HMM (Table 3.5)": high["online"],
                       LAG1: high["lag1"],
                       "high-level HMM, Viterbi over the finished session": high["viterbi"]},
            "hard_classes": report.hard_classes(
                {"low-level HMMs": low, "Bayesian model": mid, "high-level HMM": high["online"],
                 LAG1: high["lag1"]},
                A.HARD_GROUPS["pour/stir/fill (arm)"]),
            "p_action_given_object (Table 3.1)": {
                o: {a: round(float(om.p_a_given_o[i, j]), 3) for j, a in enumerate(acts)}
                for i, o in enumerate(objects)},
            "online_errors": sources,
            **({"alike_votes_pooled": online_and_late(truth, pooled, acts)}
               if evidence == "soft" else {}),
            "adapted_to_subject": online_and_late(truth, adapted, acts),
            "routine_alone": {"alike": list(ALIKE_ACTIONS), **routine_alone(
                train_pairs, [[(s.action, s.target) for s in r.segments] for r in tests],
                acts, objects)},
            "per_subject (Fig. 3.14)": per_subject}


def breakfast_states(train_pairs: list[tuple[str, str]], acts: tuple[str, ...],
                     objects: list[str]) -> tuple[bayes.ObjectActionModel, list[tuple[str, str]]]:
    """P(A | O) counted from the training executions' (action, object) pairs (Table 3.1), and
    the high-level HMM's states (3.3.4): the action(object) pairs it makes likelier than 0.05."""
    om = bayes.ObjectActionModel(acts, tuple(objects)).fit(train_pairs)
    pairs = [(a, o) for o in objects for a in acts
             if om.p_a_given_o[objects.index(o), acts.index(a)] > 0.05]
    return om, pairs


#: breakfast's actions performed alike at one receptacle (the arm cannot tell them apart), and
#: the label :func:`pad.core.sequence.alike_blind` gives them at one object
ALIKE_ACTIONS = A.HARD_GROUPS["pour/stir/fill (arm)"]
ALIKE = "pour/stir/fill"


def pool_alike(votes: dict[tuple[str, str], float],
               alike: tuple[str, ...] = ALIKE_ACTIONS) -> dict[tuple[str, str], float]:
    """An execution's window votes with those for the ``alike`` actions at one object shared
    equally among them: how the votes split among the alike actions no longer speaks; the
    object, the routine and the share of the votes outside the alike actions (a stir's windows
    taken for shake) still do."""
    out: dict[tuple[str, str], float] = {}
    for (a, o), w in votes.items():
        for b in (alike if a in alike else (a,)):
            out[(b, o)] = out.get((b, o), 0.0) + w / (len(alike) if a in alike else 1)
    return out


def routine_alone(train_pairs: list[tuple[str, str]], test_sessions: list[list[tuple[str, str]]],
                  acts: tuple[str, ...], objects: list[str],
                  alike: tuple[str, ...] = ALIKE_ACTIONS) -> dict[str, float]:
    """Table 3.5's mean accuracy over the classes when the routine alone tells the ``alike``
    actions at one object apart: the high level's π_h and A_h counted from the training
    session's true pairs as ``pad eval breakfast`` counts them, every test execution's object
    and every other action observed right (:func:`alike_blind_decisions`); online and one step
    late, over the test sessions' executions pooled."""
    _, pairs = breakfast_states(train_pairs, acts, objects)
    hh = SequenceHMM(pairs, [0]).fit_transitions([[p for p in train_pairs if p in pairs]])
    blind = alike_blind(hh, lambda p: (ALIKE, p[1]) if p[0] in alike else p)
    truth, dec = [], {"online": [], "lag1": []}
    for steps in test_sessions:
        truth += [acts.index(a) for a, _ in steps]
        for how, d in alike_blind_decisions(blind, steps, alike, pairs, acts).items():
            dec[how] += d
    return online_and_late(truth, dec, acts)


def online_and_late(truth: list[int], decisions: dict[str, list[int]],
                    acts: tuple[str, ...]) -> dict[str, float]:
    """Table 3.5's mean accuracy over the classes of the ``online`` and one-step-late (``lag1``)
    decisions of the same executions."""
    return {name: report.summary(report.confusion(truth, decisions[how], len(acts)),
                                 acts)["mean_accuracy"]
            for name, how in (("online", "online"), ("one step late", "lag1"))}


def evaluate_breakfast_routine(seeds: range, train_repeats: int = 6, test_repeats: int = 3,
                               test_sessions: int = 3,
                               progress: Callable[[str], None] = lambda s: None) -> dict:
    """:func:`routine_alone` for each of ``seeds``, on the very routines ``pad eval breakfast
    --seed K`` draws (the steps of its training and test sessions, drawn before anything is
    rendered, so this needs no simulation): how far the routine alone takes the high level
    when pour, stir and fill at one object carry no motion evidence, and how it varies from
    one seed's test set to the next."""
    per_seed = []
    for k, seed in enumerate(seeds):
        def steps(role: str, repeats: int, i: int = 0) -> list[tuple[str, str]]:
            rng = np.random.default_rng(sc.session_seed(seed, role, i))
            return [(s.action, s.target) for s in sc.steps_for("breakfast", rng, repeats)[0]]

        level = routine_alone(steps("train", train_repeats),
                              [steps("test", test_repeats, i) for i in range(test_sessions)],
                              A.BREAKFAST_ACTIONS,
                              [o for o, c in catalog.CATALOG.items() if c.kind == "breakfast"])
        per_seed.append((seed, level["online"], level["one step late"]))
        if (k + 1) % 100 == 0 or k + 1 == len(seeds):
            progress(f"seeds {k + 1}/{len(seeds)}")

    def spread(col: int) -> dict:
        v = np.array([row[col] for row in per_seed])
        return {"mean": round(float(v.mean()), 4), "min": round(float(v.min()), 3),
                "max": round(float(v.max()), 3), "seeds_at_or_above_0.95": int((v >= 0.95).sum()),
                "share_at_or_above_0.95": round(float((v >= 0.95).mean()), 3)}

    return {"evaluation": "breakfast-routine", "seeds": [seeds[0], seeds[-1]],
            "train_repeats": train_repeats, "test_repeats": test_repeats,
            "test_sessions": test_sessions, "alike": list(ALIKE_ACTIONS),
            "online": spread(1), "one step late": spread(2),
            "per_seed": [[s, on, late] for s, on, late in per_seed]}


def alike_blind_decisions(blind: SequenceHMM, steps: list[tuple[str, str]],
                          alike: tuple[str, ...], pairs,
                          acts: tuple[str, ...]) -> dict[str, list[int]]:
    """The high level on one session with the routine alone telling the ``alike`` actions
    apart (:func:`pad.core.sequence.alike_blind`): each execution's action decided online and
    one step late from the session's true (action, object) ``steps`` with the alike actions at each
    object merged — every object right, every other action right, and no motion evidence
    between the alike ones. The recognizer's high level above it is what the motion adds; below
    it, what the lower levels' errors cost. A pair the training never saw is observed as nothing
    (uniform)."""
    uniform = np.ones(len(blind.observations))
    obs = []
    for action, target in steps:
        i = blind.observation_index((ALIKE, target) if action in alike else (action, target))
        obs.append(uniform if i is None else i)
    return {how: [acts.index(pairs[int(p.argmax())][0]) for p in post]
            for how, post in (("online", blind.filter(obs)), ("lag1", blind.fixed_lag(obs, 1)))}


def online_error_sources(truth, online, lag1, object_wrong) -> dict[str, int]:
    """Where the online high level's errors (Table 3.5's level) are, over one session's
    executions in order: how many there are, how many of them had the object the high level
    observed wrong or missing (the object recognizer's draw, another object or none under the
    hand), how many came right after an execution whose object was, and how many one step late
    (:data:`LAG1`) gets right."""
    err = [i for i, (t, d) in enumerate(zip(truth, online)) if t != d]
    return {"n": len(err),
            "own object wrong or missing": sum(bool(object_wrong[i]) for i in err),
            "after an execution whose object was wrong or missing":
                sum(i > 0 and bool(object_wrong[i - 1]) for i in err),
            "right one step late": sum(lag1[i] == truth[i] for i in err)}


# --- ch. 4 and 5.4.2: fine and PAD actions ------------------------------------------------------

def execution_object(per_window: np.ndarray, seg, W: int, only: np.ndarray | None = None) -> int:
    """One execution's object: the most frequent class index (``per_window`` (N,), −1 for
    none) over its windows (:func:`segment_vote`'s), or over those of them where ``only`` (N,)
    bool holds; −1 if there are none. "None" is a vote like a class and wins a tie with one:
    this says what the level above was given in most windows, where :func:`execution_pairs`
    asks which class was seen at all."""
    sl = _window_range(seg, W)
    d = np.asarray(per_window, int)[sl]
    if only is not None:
        d = d[np.asarray(only, bool)[sl]]
    return int(np.bincount(d + 1).argmax()) - 1 if len(d) else -1


def assembly_error_sources(executions: list[tuple]) -> dict[str, int]:
    """Where a fine or PAD level's errors are. ``executions`` of (action, decided action or
    None for "not detected", part acted on, part by the hand, part seen, tool in use, tool by
    the hand, tool seen): objects as class names, None for none or not seen; "by the hand" is
    what :func:`nearest` finds there (the simulator's geometry and the rule of 3.4.1), "seen"
    what the drawn object recognizer made of that object. Each error is counted once, under
    the first that applies: not detected (the motion level's threshold); no tool by the hand
    while one is in use; another tool by the hand (also one by the hand while none is in use);
    the tool in use not seen (missed, or taken for an object of another kind); another tool
    seen; no part by the hand; another part by the hand; the part not seen or taken for
    another; or else the objects seen right (the motion evidence outvoted them). Over every
    execution with a tool in use: how often it was not by the hand, and, when it was, how
    often the draw did not see it as a tool or took it for another."""
    out = dict.fromkeys((
        "n", "not detected", "no tool by the hand", "another tool by the hand",
        "tool in use not seen", "another tool seen", "no part by the hand",
        "another part by the hand", "part not seen or taken for another", "objects seen right",
        "executions with a tool in use", "their tool not by the hand", "their tool not seen",
        "their tool taken for another"), 0)
    for action, decided, part, part_near, part_seen, tool, tool_near, tool_seen in executions:
        if tool is not None:
            out["executions with a tool in use"] += 1
            out["their tool not by the hand"] += tool_near != tool
            out["their tool not seen"] += tool_near == tool and tool_seen is None
            out["their tool taken for another"] += tool_near == tool and tool_seen not in (
                None, tool)
        if decided == action:
            continue
        out["n"] += 1
        why = ("not detected" if decided is None else
               "no tool by the hand" if tool is not None and tool_near is None else
               "another tool by the hand" if tool_near != tool else
               "tool in use not seen" if tool is not None and tool_seen is None else
               "another tool seen" if tool_seen != tool else
               "no part by the hand" if part_near is None else
               "another part by the hand" if part_near != part else
               "part not seen or taken for another" if part_seen != part else
               "objects seen right")
        out[why] += 1
    return out


def _by_hand(rec: Recording, near: np.ndarray, among: list[str], W: int) -> np.ndarray:
    """(N windows,) index in ``among`` of the class of the object by the hand (``near`` (T,),
    :func:`nearest`'s instance per frame, 3.4.1) at each window's last frame, −1 none: the
    windows of :func:`_context_per_window`."""
    return np.array([among.index(rec.objects[i]) if i >= 0 else -1 for i in near[W - 1:]],
                    int)


def final_level_errors(tests: list[Recording], cache: dict, seen_by_rec: dict, level: str,
                       acts, parts, tools, W: int) -> dict:
    """:func:`assembly_error_sources` of the final level (Type 6, Table 4.7 / 5.3, named
    ``level``) over the test executions, from ``cache`` (each recording's levels) and
    ``seen_by_rec`` (each recording's part and tool seen per window, of
    :func:`_context_per_window`, and by the hand per frame, of :func:`nearest`). An object's
    "seen" is taken over the windows where it was the one by the hand, so that a draw is not
    blamed for windows where the hand was elsewhere."""
    def name(among, i: int):
        return among[i] if i >= 0 else None

    rows = []
    for rec in tests:
        post, det = cache[id(rec)]["selected+bayes"]
        decided = post.argmax(1)
        part_seen, tool_seen, part_near, tool_near = seen_by_rec[id(rec)]
        seen = {"part": part_seen, "tool": tool_seen}
        near = {"part": _by_hand(rec, part_near, parts, W),
                "tool": _by_hand(rec, tool_near, tools, W)}
        for s in rec.segments:
            objs = []
            for kind, among in (("part", parts), ("tool", tools)):
                k = execution_object(near[kind], s, W)
                objs.append((name(among, k), name(among, execution_object(
                    seen[kind], s, W, only=(near[kind] == k) & (k >= 0)))))
            (part_near, part_seen), (tool_near, tool_seen) = objs
            rows.append((s.action, name(acts, segment_vote(decided, det, s, W)), s.target,
                         part_near, part_seen, s.tool, tool_near, tool_seen))
    return {"level": level, **assembly_error_sources(rows)}


def select(train: Recording, actions) -> tuple[dict[str, list[str]], tuple[int, ...], np.ndarray]:
    """Feature-level fusion's selection (Eq. 4.3, Table 4.3): per action, the candidate features
    with ρ over :data:`FEATURE_THRESHOLD`; the HMMs use the union (4.4.2: "they are all
    considered for each HMM model")."""
    cand = feature_indices(CANDIDATES)
    segs = {a: [x[:, cand] for x in v] for a, v in training_segments(train, actions).items()}
    acts, rho = fusion.variance_ratio(segs)
    chosen = fusion.select_features(rho, FEATURE_THRESHOLD)
    per_action = {a: [FEATURES[cand[i]] for i in c] for a, c in zip(acts, chosen)}
    union = tuple(sorted({cand[i] for c in chosen for i in c}))
    return per_action, union, rho


def evaluate_assembly(scenario: str, object_context: ObjectContext, train_repeats: int = 10,
                      test_repeats: int = 4, test_subjects: str = "fine:2,3,4,5",
                      seed: int = 0, emission: str = "categorical",
                      progress: Callable[[str], None] = lambda s: None) -> dict:
    """``fine`` (ch. 4: Tables 4.3, 4.5–4.7, Fig. 4.17) or ``pad-actions`` (5.4.2: Tables 5.2,
    5.3): the HMM types of Table 4.4, decision- and feature-level fusion, and the part + tool
    Bayesian model on top of each."""
    acts = tuple(A.FINE_ACTIONS if scenario == "fine" else A.PAD_ACTIONS)
    setup = Setup(scenario, acts, subject_set("fine:1")[0], subject_set(test_subjects),
                  train_repeats, test_repeats, seed, emission, progress)
    train, held, tests = _record(setup)
    per_action, union, rho = select(train, acts)
    banks = {g: fit_bank(train, setup, GROUPS[g], g) for g in ("arm", "fingers", "force")}
    banks["selected"] = fit_bank(train, setup, union, "selected-feature")
    for bank in banks.values():   # P(ψ_a | λ_j)'s temperature from the held-out session
        bank.calibrate_temperature(training_segments(held, acts))
    W = banks["arm"].window
    parts = [o for o, c in catalog.CATALOG.items() if c.kind == "part"]
    tools = [o for o, c in catalog.CATALOG.items() if c.kind == "tool"]
    ptm = bayes.PartToolActionModel(acts, tuple(parts), tuple(tools) + (None,)).fit(
        (s.action, s.target, s.tool) for s in train.segments)
    rng = np.random.default_rng([seed, 4])

    def levels(rec: Recording):
        out = {}
        for g, bank in banks.items():
            _, L, det = window_level(bank, rec)
            out[g] = (L[:, _align(bank.actions, acts)], det)
        part_near, tool_near = nearest(rec, "part"), nearest(rec, "tool", **TOOL_IN_USE)
        p_part, part_seen = _context_per_window(rec, "part", object_context, parts, rng, W,
                                                near=part_near)
        p_tool, tool_seen = _context_per_window(rec, "tool", object_context, tools, rng, W,
                                                **TOOL_IN_USE, near=tool_near)
        prior = ptm.prior(p_part, p_tool)
        G = np.stack([out[g][0] for g in ("arm", "fingers", "force")], 1)     # (N, 3, I)
        dec_fused, chosen = fusion.decision_fusion(G)
        det_any = np.any([out[g][1] for g in ("arm", "fingers", "force")], 0)
        L_dec = G[np.arange(len(G)), chosen]
        out["decision"] = (L_dec, det_any)
        out["decision+bayes"] = (bayes.normalise(L_dec * prior), det_any)
        out["selected+bayes"] = (bayes.normalise(out["selected"][0] * prior),
                                 out["selected"][1])
        return out, (part_seen, tool_seen, part_near, tool_near)

    progress("scoring the test sessions")
    scored = {id(r): levels(r) for r in tests}
    cache = {k: v[0] for k, v in scored.items()}
    seen_by_rec = {k: v[1] for k, v in scored.items()}
    names = {"arm": "Type 1: arm motion HMMs", "fingers": "Type 2: finger motion HMMs",
             "force": "Type 3: force HMMs", "selected": "Type 4: selected-feature HMMs",
             "decision": "decision-level fusion", "decision+bayes":
             "Type 5: decision-level fusion + Bayesian model", "selected+bayes":
             "Type 6: feature-level fusion + Bayesian model"}
    tables, per_subject = {}, {}
    for key, name in names.items():
        t, s = _score_segments(tests, acts, lambda r: (cache[id(r)][key][0].argmax(1),
                                                       cache[id(r)][key][1]), W)
        tables[name] = t
        for sub, v in s.items():
            per_subject.setdefault(sub, {})[name] = v
    return {"evaluation": scenario, "train_subject": "1",
            "test_subjects": [s.id for s in setup.test_subjects], "seed": seed,
            "emission": emission, "window": W, "object_misses_drawn": object_context.misses,
            "feature_selection (Table 4.3)": {"threshold": FEATURE_THRESHOLD,
                                              "per_action": per_action,
                                              "union": [FEATURES[i] for i in union]},
            "levels": tables,
            "hard_classes": report.hard_classes(tables, A.HARD_GROUPS["sawing/rasping (arm)"]),
            "final_level_errors": final_level_errors(tests, cache, seen_by_rec,
                                                     names["selected+bayes"], acts, parts,
                                                     tools, W),
            "per_subject": per_subject}
