"""The high-level HMM of sequential constraints (dissertation 3.3.4, Fig. 3.7–3.9).

States are action(object) pairs, e.g. drink(cup) and drink(milk box) are different states. The
transition matrix A_h is counted from the training action sequences; the emission matrix B_h is
"the accuracy matrix of each action/object pair given the decision from the Bayesian network":
P(mid-level decision | true pair), measured on held-out training data. Online, forward filtering
(the "Bayesian filtering" of Fig. 3.9) turns each new mid-level decision into a posterior over
the pairs; over a finished sequence, Viterbi gives the most likely sequence of pairs. Between the
two, fixed-lag smoothing decides each step once the next ``lag`` steps are in, P(x_t | o_1..o_t+lag)
(:meth:`SequenceHMM.fixed_lag`): a decision one step late uses what follows a step, as Viterbi
does, but needs no finished sequence.

The observations are tuples of what the mid level decided — (action, object) for breakfast,
(action, part, tool) for PAD's steps (5.4.2) — and :meth:`SequenceHMM.fit_factored_emissions`
counts B_h per component (each given the true state) and multiplies them, because a held-out
session of a few dozen steps cannot fill a table over every combination.

An observation is either one decision (an index into the alphabet) or *soft evidence*: weights
q(o) over the alphabet, e.g. the share of an execution's windows that decided each pair. Its
likelihood is Σ_o B_h[s, o] q(o), the likelihood of one window's decision drawn at random from the
execution (with B_h counted the same way, from window shares of held-out executions). A split
vote (53 % pour, 47 % stir) then leaves the decision to the sequential constraint, where the
majority alone would be taken as a confident "pour". One-hot weights are the hard decision.

Whose decisions are observed is the caller's choice: the dissertation's are the Bayesian
network's; breakfast's evaluation observes the low-level HMMs' with the object under the hand
(``votes_from``, :func:`pad.evals.actions.evaluate_breakfast`), because the states' own
transitions and object emissions already hold the Bayesian model's P(A | O).
"""
from __future__ import annotations

import itertools
from typing import Callable, Hashable, Iterable, Sequence

import numpy as np

START = "<start>"
#: what the high level is given of an execution or step: its window shares or its decision
EVIDENCE = ("soft", "hard")
#: whose window decisions those are: the low-level HMMs' or the Bayesian model's
VOTES_FROM = ("low", "mid")


def check_observation_kind(evidence: str, votes_from: str) -> None:
    """ValueError naming the value when ``evidence`` is not in :data:`EVIDENCE` or
    ``votes_from`` not in :data:`VOTES_FROM`."""
    if evidence not in EVIDENCE:
        raise ValueError(f"evidence must be 'soft' or 'hard', got {evidence!r}")
    if votes_from not in VOTES_FROM:
        raise ValueError(f"votes_from must be 'low' or 'mid', got {votes_from!r}")


class SequenceHMM:
    """λ_h = (A_h, B_h, π_h) over ``states``; observations are indices into ``observations``
    (the mid-level's decision alphabet, which may include "not detected")."""

    def __init__(self, states: Sequence[Hashable], observations: Sequence[Hashable],
                 alpha: float = 0.1):
        self.states, self.observations, self.alpha = tuple(states), tuple(observations), alpha
        self._index = {o: i for i, o in enumerate(self.observations)}
        n, k = len(self.states), len(self.observations)
        self.startprob = np.full(n, 1.0 / n)
        self.transmat = np.full((n, n), 1.0 / n)
        self.emissionprob = np.full((n, k), 1.0 / k)
        #: fit_factored_emissions' counts per component, kept for :func:`adapted_posteriors`
        self.factor_counts: list[np.ndarray] | None = None

    def fit_transitions(self, sequences: Iterable[Sequence[Hashable]]) -> "SequenceHMM":
        """Count π_h and A_h from training sequences of states (additively smoothed)."""
        n = len(self.states)
        pi = np.zeros(n)
        A = np.zeros((n, n))
        for seq in sequences:
            idx = [self.states.index(s) for s in seq]
            if not idx:
                continue
            pi[idx[0]] += 1
            for a, b in zip(idx[:-1], idx[1:]):
                A[a, b] += 1
        self.startprob = (pi + self.alpha) / (pi + self.alpha).sum()
        self.transmat = (A + self.alpha) / (A + self.alpha).sum(1, keepdims=True)
        return self

    def fit_emissions(self, pairs: Iterable[tuple], alpha: float = 0.5) -> "SequenceHMM":
        """B_h from (true state, mid-level decision[, weight]) of held-out training data; a
        weight (default 1) counts a decision fractionally (soft evidence: window shares)."""
        B = np.zeros((len(self.states), len(self.observations)))
        for s, o, w in map(_weighted, pairs):
            B[self.states.index(s), self.observations.index(o)] += w
        self.emissionprob = (B + alpha) / (B + alpha).sum(1, keepdims=True)
        self.factor_counts = None            # this B_h is not factored: nothing to adapt
        return self

    def fit_factored_emissions(self, pairs: Iterable[tuple], alpha: float = 0.1
                               ) -> "SequenceHMM":
        """B_h for tuple observations (e.g. (action, part, tool)) as the product of each
        component's P(o_j | true state), counted from (true state, decision[, weight]) of
        held-out data (a weight, default 1, counts the decision fractionally) and additively
        smoothed over that component's values; the observation alphabet must be the full
        product of the components' values (:func:`product_alphabet`)."""
        obs = self.observations
        if not obs or not all(isinstance(o, tuple) for o in obs):
            raise ValueError("factored emissions need tuple observations (product_alphabet)")
        width = len(obs[0])
        values = [tuple(dict.fromkeys(o[j] for o in obs)) for j in range(width)]
        if len(set(obs)) != len(obs) or set(obs) != set(itertools.product(*values)):
            raise ValueError("the observation alphabet is not the product of its components' "
                             "values (build it with product_alphabet)")
        counts = [np.zeros((len(self.states), len(v))) for v in values]
        for s, o, w in map(_weighted, pairs):
            if len(o) != width:
                raise ValueError(f"observation {o!r} has {len(o)} components, the alphabet "
                                 f"{width}")
            if s not in self.states:
                raise ValueError(f"true state {s!r} is not one of the HMM's states")
            i = self.states.index(s)
            for j, v in enumerate(o):
                if v not in values[j]:
                    raise ValueError(f"observation {o!r}: component {j} value {v!r} is not in "
                                     f"the alphabet ({values[j]})")
                counts[j][i, values[j].index(v)] += w
        self.factor_counts, self._factor_alpha = counts, alpha
        self._factor_index = [np.array([values[j].index(o[j]) for o in obs])
                              for j in range(width)]
        self.emissionprob = self.factored(counts)
        return self

    def factored(self, counts: Sequence[np.ndarray]) -> np.ndarray:
        """(n, K) B_h from per-component counts (as :meth:`fit_factored_emissions` keeps them):
        the product of each component's additively smoothed P(o_j | state)."""
        if self.factor_counts is None:
            raise ValueError("B_h is not factored (fit_factored_emissions first)")
        B = np.ones((len(self.states), len(self.observations)))
        for c, ix in zip(counts, self._factor_index):
            B *= ((c + self._factor_alpha) / (c + self._factor_alpha).sum(1, keepdims=True))[:, ix]
        return B

    def observation_index(self, o: Hashable) -> int | None:
        """The index of observation ``o`` in the alphabet; None if it is not in it."""
        return self._index.get(o)

    def evidence(self, o) -> np.ndarray:
        """(n,) P(o | state): B_h's column for a decision (an index), or Σ_o B_h[:, o] q(o)
        for soft evidence q (weights over the alphabet, normalised here)."""
        if isinstance(o, (int, np.integer)):
            return self.emissionprob[:, int(o)]
        q = np.asarray(o, float)
        if q.shape != (len(self.observations),):
            raise ValueError(f"soft evidence has shape {q.shape}, the alphabet "
                             f"{len(self.observations)} observations")
        if not np.isfinite(q).all() or (q < 0).any() or q.sum() <= 0:
            raise ValueError("soft evidence must be non-negative, finite weights with a "
                             "positive sum")
        return self.emissionprob @ (q / q.sum())

    def soft(self, weights: dict) -> np.ndarray:
        """Soft evidence over the alphabet from {observation: weight}."""
        q = np.zeros(len(self.observations))
        for o, w in weights.items():
            i = self._index.get(o)
            if i is None:
                raise ValueError(f"observation {o!r} is not in the alphabet")
            q[i] += w
        return q

    def filter(self, observations: Sequence) -> np.ndarray:
        """(T, n) forward-filtered posteriors P(state_t | o_1..o_t); each observation a decision
        index or soft evidence (:meth:`evidence`)."""
        out = np.empty((len(observations), len(self.states)))
        p = None
        for t, o in enumerate(observations):
            p = self.step(p, o)
            out[t] = p
        return out

    def step(self, p_prev: np.ndarray | None, o) -> np.ndarray:
        """One online filtering step: predict with A_h, correct with the evidence of ``o``."""
        pred = self.startprob if p_prev is None else p_prev @ self.transmat
        post = pred * self.evidence(o)
        return post / post.sum()

    def fixed_lag(self, observations: Sequence, lag: int = 1) -> np.ndarray:
        """(T, n) P(state_t | o_1..o_min(t+lag, T)): each step decided once the ``lag`` steps
        after it are observed (the last steps of a sequence with what there is). ``lag`` 0 is
        :meth:`filter`; a lag of the whole sequence is forward–backward's posterior. Each row
        is the filtered α_t times the backward message β_t over the lag steps only (Rabiner
        1989, Eq. 27 with the backward pass of Eq. 24–25 cut at t + lag), normalised. Written
        here because hmmlearn's forward–backward takes neither soft evidence nor a lag."""
        if int(lag) != lag or lag < 0:
            raise ValueError(f"lag must be a whole number of steps ≥ 0, got {lag!r}")
        alpha = self.filter(observations)
        ev = [self.evidence(o) for o in observations]
        T = len(observations)
        out = np.empty_like(alpha)
        for t in range(T):
            beta = np.ones(len(self.states))
            for s in range(min(t + int(lag), T - 1), t, -1):
                beta = self.transmat @ (ev[s] * beta)
                beta /= beta.sum()
            post = alpha[t] * beta
            out[t] = post / post.sum()
        return out

    def viterbi(self, observations: Sequence) -> list[int]:
        """Most likely state sequence (indices) for a finished observation sequence (decision
        indices or soft evidence)."""
        T = len(observations)
        if T == 0:
            return []
        logA = np.log(self.transmat)
        delta = np.log(self.startprob) + np.log(self.evidence(observations[0]))
        back = np.zeros((T, len(self.states)), int)
        for t in range(1, T):
            cand = delta[:, None] + logA
            back[t] = cand.argmax(0)
            delta = cand.max(0) + np.log(self.evidence(observations[t]))
        path = [int(delta.argmax())]
        for t in range(T - 1, 0, -1):
            path.append(int(back[t, path[-1]]))
        return path[::-1]


def adapted_posteriors(hh: SequenceHMM, observations: Sequence, component: int = 0,
                       weight: float = 1.0, lags: Sequence[int] = (0, 1)) -> dict[int, np.ndarray]:
    """Decoding with one component of the factored B_h adapted to the sequence being decoded:
    {lag: (T, n) P(state_t | o_1..o_t+lag)}, where that posterior's B_h has the component's
    held-out counts plus ``weight`` times the counts of o_1..o_t+lag − 1, each observation's
    share of the component's values q_s(value) counted for each state by its responsibility
    P(state_s | those observations) from forward–backward over them. That is one EM iteration
    over the prefix per new observation, with the held-out counts as the MAP prior (each
    held-out execution as heavy as one decoded one at weight 1). The observations are counted
    as the held-out executions were (their window shares), which is not the exact E-step of the
    soft evidence's mixture likelihood Σ_o B_h[s, o] q(o): that would weight each window share
    by B_h[s, o] too and so adapt more slowly toward what B_h does not yet expect. The cost
    grows with T² (a forward–backward over the prefix per step), fine for a session of a few
    hundred executions, not a constant-cost online update.
    The component (0: the action the low level decided) is the one that changes with who is
    demonstrating: a new subject's stir may look to the low level like subject 1's pour, and
    the routine around it (a stir after a pour at the bowl, never a stir after a stir) tells
    the model so. Causal: step t's posterior uses no observation after t + lag. Needs
    :meth:`SequenceHMM.fit_factored_emissions`. Written here because hmmlearn's EM takes no
    soft evidence and does not factor B_h."""
    if hh.factor_counts is None:
        raise ValueError("adapted_posteriors needs factored emissions (fit_factored_emissions)")
    if not 0 <= component < len(hh.factor_counts):
        raise ValueError(f"component {component} is not one of B_h's "
                         f"{len(hh.factor_counts)} components")
    if not (np.isfinite(weight) and weight >= 0) or any(int(l) != l or l < 0 for l in lags):
        raise ValueError(f"weight must be ≥ 0 and lags whole numbers ≥ 0, got {weight!r}, "
                         f"{list(lags)!r}")
    T, n, K = len(observations), len(hh.states), len(hh.observations)
    q = np.zeros((T, K))
    for t, o in enumerate(observations):
        if isinstance(o, (int, np.integer)):
            q[t, int(o)] = 1.0
        else:
            hh.evidence(o)                       # the same checks as any soft evidence
            q[t] = np.asarray(o, float) / np.sum(o)
    ix = hh._factor_index[component]
    values = np.zeros((T, hh.factor_counts[component].shape[1]))
    np.add.at(values.T, ix, q.T)                 # (T, values) the component's share of q_t
    counts = list(hh.factor_counts)
    expected = np.zeros_like(counts[component])
    smoothed = []                                # [t]: P(state_s | o_1..o_t), s ≤ t
    for t in range(T):
        counts[component] = hh.factor_counts[component] + weight * expected
        ev = hh.factored(counts) @ q[:t + 1].T   # (n, t + 1) P(o_s | state) under this B_h
        gamma = _forward_backward(hh.startprob, hh.transmat, ev.T)
        smoothed.append(gamma)
        expected = gamma.T @ values[:t + 1]
    return {int(l): np.array([smoothed[min(t + int(l), T - 1)][t] for t in range(T)])
            .reshape(T, n) for l in lags}


def _forward_backward(pi: np.ndarray, A: np.ndarray, ev: np.ndarray) -> np.ndarray:
    """(T, n) P(state_t | all T observations) from (T, n) evidence, scaled forward–backward
    (Rabiner 1989, Eq. 27)."""
    T, n = ev.shape
    alpha, beta = np.empty((T, n)), np.ones((T, n))
    for t in range(T):
        a = (pi if t == 0 else alpha[t - 1] @ A) * ev[t]
        alpha[t] = a / a.sum()
    for t in range(T - 2, -1, -1):
        b = A @ (ev[t + 1] * beta[t + 1])
        beta[t] = b / b.sum()
    g = alpha * beta
    return g / g.sum(1, keepdims=True)


def alike_blind(hh: SequenceHMM, label: Callable[[Hashable], Hashable]) -> SequenceHMM:
    """λ_h's states, π_h and A_h with B_h replaced by "the lower levels are right, except that
    states with the same ``label`` cannot be told apart": each state emits its label with
    certainty. Filtering the labels of a true sequence with it is the best any online decoder of
    this λ_h can do when those states' motions carry nothing (e.g. pour and stir at the same
    bowl): the level the routine alone gives; a recognizer above it has motion evidence that
    tells the alike states apart. Decode with :meth:`SequenceHMM.observation_index` of
    ``label(state)``."""
    labels = list(dict.fromkeys(label(s) for s in hh.states))
    out = SequenceHMM(hh.states, labels, hh.alpha)
    out.startprob, out.transmat = hh.startprob.copy(), hh.transmat.copy()
    out.emissionprob = np.array([[float(label(s) == lab) for lab in labels] for s in hh.states])
    return out


def _weighted(item: tuple) -> tuple:
    """(state, observation[, weight]) → (state, observation, weight)."""
    if len(item) == 2:
        return (*item, 1.0)
    if len(item) == 3 and float(item[2]) >= 0:
        return (item[0], item[1], float(item[2]))
    raise ValueError(f"expected (state, observation[, weight ≥ 0]), got {item!r}")


def product_alphabet(*components: Sequence[Hashable]) -> list[tuple]:
    """Every combination of the components' values, in a fixed order (the last varies fastest):
    the observation alphabet of :meth:`SequenceHMM.fit_factored_emissions`."""
    return list(itertools.product(*components))
