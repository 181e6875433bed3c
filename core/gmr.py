"""Trajectory learning from demonstrations (2.3.3, 6.2): length normalisation, a GMM over
(time, state) and Gaussian Mixture Regression of the state on time with its variances —
Eq. 2.3–2.9 (Calinon et al.). The GMM is scikit-learn's ``GaussianMixture`` (EM, k-means
initialisation, seeded); the regression is the closed form of Eq. 2.5–2.9, written here because
scikit-learn has no conditioning of a mixture (the ``gmr`` package, which does, is the
independent check in the tests).
"""
from __future__ import annotations

import numpy as np
from scipy.special import logsumexp
from scipy.stats import multivariate_normal
from sklearn.mixture import GaussianMixture

VARIANCES = ("calinon", "total")


def normalise_length(traj: np.ndarray, n: int) -> np.ndarray:
    """A (T, d) trajectory resampled to ``n`` steps, linearly in its own time (6.2: "the
    normalization is to make each demonstration have the same data length")."""
    x = np.asarray(traj, float)
    if x.ndim == 1:
        x = x[:, None]
    if len(x) < 2:
        raise ValueError(f"a trajectory needs at least 2 samples, got {len(x)}")
    if n < 2:
        raise ValueError(f"n must be ≥ 2, got {n}")
    s, u = np.linspace(0, 1, len(x)), np.linspace(0, 1, n)
    return np.stack([np.interp(u, s, x[:, j]) for j in range(x.shape[1])], 1)


class TrajectoryGMR:
    """GMM of K components on (t, ε^S) of N demonstrations, and GMR of ε^S on t.

    ``fit(demos)``: ``demos`` is (N, T, d) — already normalised to T steps — or a list of (T_i, d)
    arrays, normalised to ``steps``. Time is the step index scaled to [0, 1].
    ``predict(t)`` → (means (n, d), covariances (n, d, d)): Eq. 2.6/2.7 per component, weights
    β_k(t) ∝ π_k N(t; μ_k^T, Σ_k^TT), and Eq. 2.9 (``variance="calinon"``: Σ β_k² Σ̂_k, as the
    dissertation writes it) or the conditional mixture's own covariance (``"total"``:
    Σ β_k (Σ̂_k + ε̂_k ε̂_kᵀ) − ε̂ ε̂ᵀ, the law of total covariance).
    """

    def __init__(self, n_components: int = 3, steps: int = 100, variance: str = "calinon",
                 reg_covar: float = 1e-6, seed: int = 0):
        if n_components < 1:
            raise ValueError(f"n_components must be ≥ 1, got {n_components}")
        if variance not in VARIANCES:
            raise ValueError(f"variance {variance!r} is not one of {', '.join(VARIANCES)}")
        self.n_components, self.steps, self.variance = n_components, steps, variance
        self.reg_covar, self.seed = reg_covar, seed

    def fit(self, demos) -> "TrajectoryGMR":
        if isinstance(demos, np.ndarray) and demos.ndim == 3:
            X = np.asarray(demos, float)
        else:
            X = np.stack([normalise_length(d, self.steps) for d in demos])
        if len(X) < 1 or X.shape[1] < 2:
            raise ValueError(f"need demonstrations of ≥ 2 steps, got shape {X.shape}")
        if not np.isfinite(X).all():
            raise ValueError("demonstrations must be finite")
        n, T, d = X.shape
        if self.n_components > T:   # (sklearn's own error names samples, not time steps)
            raise ValueError(f"{self.n_components} components for demonstrations of {T} time "
                             "steps: a GMM over time takes at most one component a step")
        t = np.linspace(0, 1, T)
        data = np.concatenate([np.broadcast_to(t[None, :, None], (n, T, 1)), X], 2).reshape(-1, d + 1)
        gm = GaussianMixture(self.n_components, covariance_type="full", reg_covar=self.reg_covar,
                             random_state=self.seed, n_init=1, max_iter=500).fit(data)
        self.priors_, self.means_, self.covariances_ = gm.weights_, gm.means_, gm.covariances_
        self.demos_ = X
        self.converged_ = bool(gm.converged_)
        return self

    def weights(self, t: np.ndarray) -> np.ndarray:
        """β_{k}(t) of Eq. 2.8: (n, K), rows summing to 1."""
        t = np.atleast_1d(np.asarray(t, float))
        mu, var = self.means_[:, 0], self.covariances_[:, 0, 0]
        log = (np.log(self.priors_)[None] - 0.5 * np.log(2 * np.pi * var)[None]
               - 0.5 * (t[:, None] - mu[None]) ** 2 / var[None])
        return np.exp(log - logsumexp(log, axis=1, keepdims=True))

    def components(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Eq. 2.6 and 2.7 for every component: ε̂_k(t) (n, K, d) and Σ̂_k (K, d, d)."""
        t = np.atleast_1d(np.asarray(t, float))
        mu, S = self.means_, self.covariances_
        gain = S[:, 1:, 0] / S[:, 0, 0][:, None]                     # Σ^ST (Σ^TT)⁻¹: (K, d)
        means = mu[None, :, 1:] + gain[None] * (t[:, None, None] - mu[None, :, :1])
        covs = S[:, 1:, 1:] - gain[:, :, None] * S[:, None, 0, 1:]   # Σ^SS − Σ^ST Σ^TT⁻¹ Σ^TS
        return means, covs

    def predict(self, t: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(ε̂(t), Σ̂(t)) at ``t`` (default: the ``steps`` normalised time steps)."""
        t = np.linspace(0, 1, self.demos_.shape[1]) if t is None else np.atleast_1d(t)
        beta = self.weights(t)
        means_k, covs_k = self.components(t)
        mean = np.einsum("nk,nkd->nd", beta, means_k)
        if self.variance == "calinon":
            cov = np.einsum("nk,kde->nde", beta ** 2, covs_k)
        else:
            second = covs_k[None] + means_k[..., :, None] * means_k[..., None, :]
            cov = np.einsum("nk,nkde->nde", beta, second) - mean[:, :, None] * mean[:, None, :]
        return mean, cov

    def log_likelihood(self, demo: np.ndarray) -> float:
        """Mean log density of a (T, d) trajectory's points under the GMM of Eq. 2.3."""
        x = normalise_length(demo, self.demos_.shape[1])
        data = np.hstack([np.linspace(0, 1, len(x))[:, None], x])
        dens = sum(p * multivariate_normal(m, c, allow_singular=True).pdf(data)
                   for p, m, c in zip(self.priors_, self.means_, self.covariances_))
        return float(np.mean(np.log(np.maximum(dens, 1e-300))))
