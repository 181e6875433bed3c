"""Bayesian object/action models (dissertation 3.3.3, 4.3.3, 5.4.2).

One object (breakfast, Eq. 3.2–3.4):
    P(A_j | ψ_o, ψ_a) ∝ P(ψ_a | λ_j) · Σ_i P(A_j | O_i) · P(O_i | ψ_o)

Part and tool (assembly, Eq. 4.6–4.9):
    P(A_j | ψ_a, ψ_p, ψ_t) ∝ P(ψ_a | λ_j) · Σ_m Σ_n P(A_j | P_m, T_n) · P(P_m | ψ_p) · P(T_n | ψ_t)

P(A | O) and P(A | P, T) are counted from the training data (Table 3.1). A (part, tool) pair never
seen in training backs off to the tool's counts before the part's: "the priority of the
tool/action dependencies is higher than that of the part/action dependencies, since the tool used
usually offers more clue about the action than the part does" (5.4.2). ``None`` is the "no tool"
(N/A) value and a class like any other.
"""
from __future__ import annotations

from typing import Hashable, Iterable

import numpy as np


def normalise(p: np.ndarray, axis: int = -1) -> np.ndarray:
    """``p`` scaled to sum to 1 along ``axis`` (uniform where it sums to 0); a NaN or a
    negative entry is a caller's bug and raises rather than turning into a uniform guess."""
    p = np.asarray(p, float)
    if not np.isfinite(p).all() or (p < 0).any():
        raise ValueError(f"normalise: probabilities must be finite and ≥ 0, got {p.ravel()[:6]}")
    s = p.sum(axis, keepdims=True)
    return np.where(s > 0, p / np.where(s > 0, s, 1.0), 1.0 / p.shape[axis])


class ObjectActionModel:
    """P(A | O) from (action, object) training occurrences and Eq. 3.3/3.4 on top of the HMMs.

    ``alpha`` is the additive smoothing of the counts (a never-seen pair keeps a small chance,
    so one wrong object decision cannot make the true action impossible).
    """

    def __init__(self, actions: tuple[str, ...], objects: tuple[str, ...], alpha: float = 0.05):
        self.actions, self.objects, self.alpha = tuple(actions), tuple(objects), alpha
        self.p_a_given_o = np.full((len(objects), len(actions)), 1.0 / len(actions))

    def fit(self, pairs: Iterable[tuple[str, str]]) -> "ObjectActionModel":
        """``pairs``: (action, object) of every training execution."""
        c = np.zeros((len(self.objects), len(self.actions)))
        for a, o in pairs:
            c[self.objects.index(o), self.actions.index(a)] += 1
        self.p_a_given_o = normalise(c + self.alpha)
        return self

    def prior(self, p_o: np.ndarray) -> np.ndarray:
        """P(A_j | ψ_o) = Σ_i P(A_j | O_i) P(O_i | ψ_o) (Eq. 3.4); p_o (..., n_objects)."""
        return np.asarray(p_o, float) @ self.p_a_given_o

    def posterior(self, p_psi_a: np.ndarray, p_o: np.ndarray) -> np.ndarray:
        """P(A_j | ψ_o, ψ_a) (Eq. 3.3), normalised; p_psi_a (..., n_actions)."""
        return normalise(np.asarray(p_psi_a, float) * self.prior(p_o))


class PartToolActionModel:
    """P(A | P, T) with tool-first back-off, and Eq. 4.6–4.9 on top of the HMMs."""

    def __init__(self, actions: tuple[str, ...], parts: tuple[str, ...],
                 tools: tuple[Hashable, ...], alpha: float = 0.05):
        self.actions, self.parts, self.tools, self.alpha = (tuple(actions), tuple(parts),
                                                            tuple(tools), alpha)
        self.table = np.full((len(parts), len(tools), len(actions)), 1.0 / len(actions))

    def fit(self, triples: Iterable[tuple[str, str, Hashable]]) -> "PartToolActionModel":
        """``triples``: (action, part, tool) of every training execution (tool None = N/A)."""
        A, P, T = len(self.actions), len(self.parts), len(self.tools)
        c = np.zeros((P, T, A))
        for a, p, t in triples:
            c[self.parts.index(p), self.tools.index(t), self.actions.index(a)] += 1
        by_tool = c.sum(0)              # (T, A)
        by_part = c.sum(1)              # (P, A)
        table = np.empty_like(c)
        for m in range(P):
            for n in range(T):
                if c[m, n].sum() > 0:
                    counts = c[m, n]
                elif by_tool[n].sum() > 0:    # the tool knows more about the action (5.4.2)
                    counts = by_tool[n]
                else:
                    counts = by_part[m]
                table[m, n] = counts
        self.table = normalise(table + self.alpha)
        return self

    def prior(self, p_part: np.ndarray, p_tool: np.ndarray) -> np.ndarray:
        """P(A_j | ψ_p, ψ_t) (Eq. 4.7–4.9): Σ_m Σ_n P(A_j | P_m, T_n) P(P_m | ψ_p) P(T_n | ψ_t)."""
        return np.einsum("...m,...n,mna->...a", np.asarray(p_part, float),
                         np.asarray(p_tool, float), self.table)

    def posterior(self, p_psi_a: np.ndarray, p_part: np.ndarray, p_tool: np.ndarray
                  ) -> np.ndarray:
        """P(A_j | ψ_a, ψ_p, ψ_t) (Eq. 4.6), normalised."""
        return normalise(np.asarray(p_psi_a, float) * self.prior(p_part, p_tool))


def confusion_to_likelihood(confusion: np.ndarray, alpha: float = 0.5) -> np.ndarray:
    """Row-normalised, smoothed confusion matrix (rows true, columns decided): P(decided | true)."""
    return normalise(np.asarray(confusion, float) + alpha)


def class_posterior(decided: int, p_decided_given_true: np.ndarray,
                    prior: np.ndarray | None = None) -> np.ndarray:
    """P(O_i | ψ_o) of a recognizer that decided class ``decided``: Bayes' rule on its measured
    confusion matrix P(decided | true) (``prior`` over the true classes, default uniform)."""
    lik = np.asarray(p_decided_given_true, float)[:, decided]
    prior = np.ones(len(lik)) if prior is None else np.asarray(prior, float)
    return normalise(lik * prior)


def class_posterior_among(decided: int, p_decided_given_true: np.ndarray, classes,
                          among, floor: float = 0.0) -> np.ndarray:
    """P(O | ψ_o) over ``among`` (the parts, the tools: a subset of the recognizer's
    ``classes``, in that order) of a recognizer that decided class index ``decided``: Bayes' rule
    (Eq. 3.2's P(O | ψ_o)) with a uniform prior over ``among``. A class the recognizer has no
    row for gets 0; ``floor`` is added to each entry of the posterior over all the classes before
    the subset is renormalised."""
    classes = list(classes)
    p = class_posterior(decided, p_decided_given_true)
    return normalise(np.array([p[classes.index(c)] if c in classes else 0.0 for c in among])
                     + floor)

