"""Multimodal fusion of arm, finger and force features (dissertation 4.3.2).

Feature level (Fig. 4.6-a): the variance ratio ρ_ij of Eq. 4.3 ranks, for each action j, how much
of the (range-normalised) variance of its training data feature i carries; the features over a
threshold are that action's relevant features (Table 4.3), and the HMMs are trained on them.

Decision level (Fig. 4.6-b): one bank of HMMs per feature group; each bank's confidence index
ζ_j (Eq. 4.4) is its best likelihood over the sum of its likelihoods, and the bank with the
strongest confidence makes the decision (Eq. 4.5).
"""
from __future__ import annotations

import numpy as np


def variance_ratio(segments: dict[str, list[np.ndarray]], lo: np.ndarray | None = None,
                   hi: np.ndarray | None = None) -> tuple[tuple[str, ...], np.ndarray]:
    """ρ (F, J) of Eq. 4.3: ρ_ij = v_ij / Σ_i v_ij, v_ij the variance of feature i in action j's
    training data after each feature's range is normalised to [0, 1] (over all actions' data, or
    ``lo``/``hi`` if given). Returns (actions, ρ)."""
    actions = tuple(sorted(segments))
    if not actions:
        raise ValueError("variance_ratio needs training data for at least one action")
    allX = np.concatenate([np.concatenate(segments[a]) for a in actions])
    lo = allX.min(0) if lo is None else np.asarray(lo, float)
    hi = allX.max(0) if hi is None else np.asarray(hi, float)
    span = np.where(hi - lo > 1e-12, hi - lo, 1.0)
    v = np.stack([((np.concatenate(segments[a]) - lo) / span).var(0) for a in actions], 1)
    return actions, v / np.maximum(v.sum(0, keepdims=True), 1e-12)


def select_features(rho: np.ndarray, threshold: float, min_features: int = 1) -> list[np.ndarray]:
    """For each action (column of ρ), the indices of features with ρ_ij over ``threshold``, in
    decreasing ρ; at least the ``min_features`` strongest."""
    out = []
    for j in range(rho.shape[1]):
        order = np.argsort(-rho[:, j], kind="stable")
        keep = [i for i in order if rho[i, j] > threshold]
        if len(keep) < min_features:
            keep = list(order[:min_features])
        out.append(np.array(keep, int))
    return out


def confidence_index(likelihoods: np.ndarray) -> np.ndarray:
    """ζ of Eq. 4.4 for each bank: max_i P(ψ_a | λ_ij) / Σ_k P(ψ_a | λ_kj).

    ``likelihoods`` (..., G, I): for each of G feature groups, the likelihood of each of I
    actions (need not be normalised). Returns (..., G)."""
    p = np.asarray(likelihoods, float)
    return p.max(-1) / np.maximum(p.sum(-1), 1e-300)


def decision_fusion(likelihoods: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 4.5: (decided action index (...), chosen group index (...)) — the argmax of the
    group whose confidence index is strongest."""
    p = np.asarray(likelihoods, float)
    g = confidence_index(p).argmax(-1)
    chosen = np.take_along_axis(p, g[..., None, None], axis=-2)[..., 0, :]
    return chosen.argmax(-1), g
