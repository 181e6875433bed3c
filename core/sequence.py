"""The high-level HMM of sequential constraints (dissertation 3.3.4, Fig. 3.7–3.9).

States are action(object) pairs, e.g. drink(cup) and drink(milk box) are different states. The
transition matrix A_h is counted from the training action sequences; the emission matrix B_h is
"the accuracy matrix of each action/object pair given the decision from the Bayesian network":
P(mid-level decision | true pair), measured on held-out training data. Online, forward filtering
(the "Bayesian filtering" of Fig. 3.9) turns each new mid-level decision into a posterior over
the pairs; over a finished sequence, Viterbi gives the most likely sequence of pairs.
"""
from __future__ import annotations

from typing import Hashable, Iterable, Sequence

import numpy as np

START = "<start>"


class SequenceHMM:
    """λ_h = (A_h, B_h, π_h) over ``states``; observations are indices into ``observations``
    (the mid-level's decision alphabet, which may include "not detected")."""

    def __init__(self, states: Sequence[Hashable], observations: Sequence[Hashable],
                 alpha: float = 0.1):
        self.states, self.observations, self.alpha = tuple(states), tuple(observations), alpha
        n, k = len(self.states), len(self.observations)
        self.startprob = np.full(n, 1.0 / n)
        self.transmat = np.full((n, n), 1.0 / n)
        self.emissionprob = np.full((n, k), 1.0 / k)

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

    def fit_emissions(self, pairs: Iterable[tuple[Hashable, Hashable]], alpha: float = 0.5
                      ) -> "SequenceHMM":
        """B_h from (true state, mid-level decision) pairs of held-out training data."""
        B = np.zeros((len(self.states), len(self.observations)))
        for s, o in pairs:
            B[self.states.index(s), self.observations.index(o)] += 1
        self.emissionprob = (B + alpha) / (B + alpha).sum(1, keepdims=True)
        return self

    def filter(self, observations: Sequence[int]) -> np.ndarray:
        """(T, n) forward-filtered posteriors P(state_t | o_1..o_t)."""
        out = np.empty((len(observations), len(self.states)))
        p = None
        for t, o in enumerate(observations):
            p = self.step(p, o)
            out[t] = p
        return out

    def step(self, p_prev: np.ndarray | None, o: int) -> np.ndarray:
        """One online filtering step: predict with A_h, correct with B_h[:, o]."""
        pred = self.startprob if p_prev is None else p_prev @ self.transmat
        post = pred * self.emissionprob[:, o]
        return post / post.sum()

    def viterbi(self, observations: Sequence[int]) -> list[int]:
        """Most likely state sequence (indices) for a finished observation sequence."""
        T = len(observations)
        if T == 0:
            return []
        logA = np.log(self.transmat)
        logB = np.log(self.emissionprob)
        delta = np.log(self.startprob) + logB[:, observations[0]]
        back = np.zeros((T, len(self.states)), int)
        for t in range(1, T):
            cand = delta[:, None] + logA
            back[t] = cand.argmax(0)
            delta = cand.max(0) + logB[:, observations[t]]
        path = [int(delta.argmax())]
        for t in range(T - 1, 0, -1):
            path.append(int(back[t, path[-1]]))
        return path[::-1]
