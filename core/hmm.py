"""Low-level action HMMs (dissertation 3.3.2): one HMM per action, scored on a sliding window.

Training (3.3.2, four steps): segmented training executions of each action; the feature vectors
standardised and vector-quantised by k-means into 8 symbols (scikit-learn ``KMeans``, one codebook
per action, on that action's features — for feature-level fusion each action has its own selected
features, 4.3.2); a 10-state discrete HMM (hmmlearn ``CategoricalHMM``) fitted by EM. A Gaussian-
emission variant (hmmlearn ``GaussianHMM``, diagonal) on the standardised features is kept for
comparison.

Recognition: every window of 15 frames, step 1, is scored by every model, P(ψ_a | λ_j). hmmlearn's
``score()`` does one window and one model per call (≈200 µs, a quarter of it input checks); here
all windows × all models go through one vectorised scaled forward pass (Rabiner's scaling), which
is the same arithmetic and is checked against ``score()`` in the tests. A window starts mid-action,
so it starts from the state occupancy the model has on its own training data rather than from the
start distribution of a whole execution.

"Not detected" (3.3.2, 5.4.2: "if the outputs of all the HMMs are very small, there is no action
or it has finished") is decided by a per-model threshold, calibrated as a low quantile of the
model's own training windows, and — because a still or slowly moving hand between actions is
*very likely* under any model with a self-looping state (measured: the windows between actions
scored higher than the actions themselves) — by a threshold model as well (Lee & Kim, "An
HMM-based threshold model approach for gesture recognition", PAMI 1999): an HMM trained on the
training recording's stretches between actions, which an action model must beat. The softmax
temperature that turns scores into P(ψ_a | λ_j) is fitted on training windows (the likelihood of
the true action), so that the Bayesian level above receives calibrated probabilities rather than
near-one-hot ones.

With a shared codebook (the default: all models quantise with one k-means codebook over all the
training data) the models' likelihoods compare directly. A codebook per action maps any motion
onto that action's own symbols, which makes the best-matching model meaningless; where per-action
codebooks are used (``codebook="per-action"``) the quantisation error enters the emission as an
isotropic Gaussian around the centroid, which restores the comparison.
"""
from __future__ import annotations

import json
import logging
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

FORMAT = "pad.ActionHMMs"
FORMAT_VERSION = 1
NOT_DETECTED = "not detected"


@dataclass
class ActionModel:
    """One action's HMM: features, standardisation, codebook (discrete) and HMM parameters."""

    action: str
    features: tuple[int, ...]
    mu: np.ndarray                   # (d,) feature mean on the training data
    sd: np.ndarray                   # (d,) feature spread
    startprob: np.ndarray            # (S,)
    transmat: np.ndarray             # (S, S)
    window_start: np.ndarray         # (S,) state occupancy on training data: a window's start
    codebook: np.ndarray | None = None       # (K, d) k-means centroids (discrete)
    emissionprob: np.ndarray | None = None   # (S, K) (discrete)
    means: np.ndarray | None = None          # (S, d) (gaussian)
    variances: np.ndarray | None = None      # (S, d) (gaussian, diagonal)
    distortion: float | None = None          # per-dim quantisation variance (per-action codebook)
    threshold: float = -np.inf       # window log-likelihood below which it is "not detected"

    @property
    def discrete(self) -> bool:
        return self.codebook is not None

    def standardise(self, X: np.ndarray) -> np.ndarray:
        return (np.asarray(X, float)[:, list(self.features)] - self.mu) / self.sd

    def symbols(self, X: np.ndarray) -> np.ndarray:
        """(T,) k-means symbol of each frame (nearest centroid)."""
        Z = self.standardise(X)
        d2 = ((Z[:, None, :] - self.codebook[None]) ** 2).sum(-1)
        return d2.argmin(1)

    def emission_log(self, X: np.ndarray) -> np.ndarray:
        """(T, S) log P(x_t | state) of each frame."""
        if self.discrete:
            if self.distortion is None:
                return np.log(self.emissionprob[:, self.symbols(X)].T)
            Z = self.standardise(X)
            d2 = ((Z[:, None, :] - self.codebook[None]) ** 2).sum(-1)
            k = d2.argmin(1)
            v = self.distortion
            q = -0.5 * (d2[np.arange(len(k)), k] / v + Z.shape[1] * np.log(2 * np.pi * v))
            return np.log(self.emissionprob[:, k].T) + q[:, None]
        Z = self.standardise(X)
        diff = Z[:, None, :] - self.means[None]
        return -0.5 * ((diff ** 2 / self.variances[None]).sum(-1)
                       + np.log(2 * np.pi * self.variances).sum(-1)[None])


def windowed_forward(E_log: np.ndarray, start: np.ndarray, transmat: np.ndarray, window: int
                     ) -> np.ndarray:
    """Log-likelihood of every window of ``window`` frames, for M models at once.

    E_log (T, M, S) per-frame emission log-probabilities, start (M, S), transmat (M, S, S).
    Returns (T − window + 1, M): row n scores frames n … n + window − 1. Scaled forward algorithm
    (Rabiner 1989, eq. 91–92); per-frame offsets keep the Gaussian case from underflowing.
    """
    T = E_log.shape[0]
    N = T - window + 1
    if N <= 0:
        return np.zeros((0, E_log.shape[1]))
    off = E_log.max(-1, keepdims=True)
    E = np.exp(E_log - off)
    ll = np.zeros((N, E_log.shape[1]))
    alpha = start[None] * E[0:N]
    for k in range(window):
        if k:
            alpha = np.einsum("nms,mst->nmt", alpha, transmat) * E[k:k + N]
        c = alpha.sum(-1)
        ll += np.log(np.maximum(c, 1e-300)) + off[k:k + N, :, 0]
        alpha = alpha / np.maximum(c, 1e-300)[..., None]
    return ll


class ActionHMMs:
    """The bank of low-level action HMMs (3.3.2), scikit-learn style: ``fit`` then score.

    Parameters: ``n_states`` 10 and ``n_symbols`` 8 (the dissertation's), ``window`` 15,
    ``emission`` "categorical" (the dissertation's) or "gaussian", ``features`` the feature
    indices for every action or a dict action → indices (feature-level fusion), ``quantile`` of
    the own-training-window scores below which a model says "not detected".
    """

    def __init__(self, n_states: int = 10, n_symbols: int = 8, window: int = 15,
                 emission: str = "categorical", features: tuple[int, ...] | dict | None = None,
                 n_iter: int = 30, quantile: float = 0.02, codebook: str = "shared",
                 seed: int = 0):
        if emission not in ("categorical", "gaussian"):
            raise ValueError(f"emission must be 'categorical' or 'gaussian', got {emission!r}")
        if window < 2:
            raise ValueError(f"window must be at least 2 frames, got {window}")
        self.n_states, self.n_symbols, self.window = n_states, n_symbols, window
        self.emission, self.features, self.n_iter = emission, features, n_iter
        if codebook not in ("shared", "per-action"):
            raise ValueError(f"codebook must be 'shared' or 'per-action', got {codebook!r}")
        self.quantile, self.seed, self.codebook = quantile, seed, codebook
        self.models: list[ActionModel] = []
        self.has_background = False
        self.temperature = 1.0
        self.meta: dict = {}

    @property
    def n_actions(self) -> int:
        return len(self.models) - int(self.has_background)

    @property
    def actions(self) -> tuple[str, ...]:
        return tuple(m.action for m in self.models[:self.n_actions])

    # --- training --------------------------------------------------------------------------------
    def fit(self, segments: dict[str, list[np.ndarray]],
            background: list[np.ndarray] | None = None,
            progress: Callable[[str], None] = lambda s: None) -> "ActionHMMs":
        """``segments``: action → list of (T_i, F) feature arrays of its training executions;
        ``background``: the training recording's stretches between actions (reaching, carrying,
        idling), for the threshold model."""
        from hmmlearn import hmm
        from sklearn.cluster import KMeans
        from threadpoolctl import threadpool_limits

        # k-means on a few thousand frames: one thread. OpenMP's team on this 2-core machine
        # made it 60× slower (0.08 s → 4.8 s) whenever another process was busy.
        with threadpool_limits(1):
            return self._fit(segments, background, progress, hmm, KMeans)

    def _fit(self, segments, background, progress, hmm, KMeans) -> "ActionHMMs":
        logging.getLogger("hmmlearn").setLevel(logging.ERROR)
        self.models = []
        segments = {a: [np.asarray(s, float) for s in segs if len(s) >= self.window]
                    for a, segs in sorted(segments.items())}
        for action, segs in segments.items():
            if not segs:
                raise ValueError(f"action {action!r}: no training execution is at least "
                                 f"{self.window} frames long")
        if NOT_DETECTED in segments:
            raise ValueError(f"{NOT_DETECTED!r} is not an action name")
        calib = dict(segments)
        if background is not None:
            bg = [np.asarray(s, float) for s in background if len(s) >= self.window]
            if not bg:
                raise ValueError(f"background: no stretch is at least {self.window} frames long")
            segments = {**segments, NOT_DETECTED: bg}
        self.has_background = background is not None
        # one standardisation for every model, from all actions' training data, so that
        # distances (and the Gaussian/distortion terms) mean the same to every model
        allX = np.concatenate([np.concatenate(s) for s in segments.values()])
        g_mu, g_sd = allX.mean(0), allX.std(0)
        g_sd = np.where(g_sd > 1e-9, g_sd, 1.0)
        shared = None
        if self.codebook == "shared" and self.emission == "categorical":
            feats = {self._features_for(a, allX.shape[1]) for a in segments if a != NOT_DETECTED}
            if len(feats) != 1:
                raise ValueError("a shared codebook needs the same features for every action "
                                 "(use codebook='per-action' for per-action features)")
            f = list(feats.pop())
            progress(f"k-means codebook: {self.n_symbols} symbols from {len(allX)} frames")
            shared = KMeans(self.n_symbols, n_init=4, random_state=self.seed).fit(
                (allX[:, f] - g_mu[f]) / g_sd[f]).cluster_centers_
        for j, (action, segs) in enumerate(segments.items()):
            progress(f"HMM {j + 1}/{len(segments)}: {action} ({len(segs)} executions)")
            feats = (tuple(sorted({i for a in segments if a != NOT_DETECTED
                                   for i in self._features_for(a, allX.shape[1])}))
                     if action == NOT_DETECTED else self._features_for(action, allX.shape[1]))
            mu, sd = g_mu[list(feats)], g_sd[list(feats)]
            Z = (np.concatenate(segs)[:, list(feats)] - mu) / sd
            lengths = [len(s) for s in segs]
            seed_j = (self.seed + j) % 2 ** 32   # numpy's range; the same seeds below 2**32 - j
            rs = np.random.RandomState(seed_j)
            if self.emission == "categorical":
                if shared is not None:
                    centers = shared
                else:
                    centers = KMeans(self.n_symbols, n_init=4,
                                     random_state=seed_j).fit(Z).cluster_centers_
                d2 = ((Z[:, None] - centers[None]) ** 2).sum(-1)
                sym = d2.argmin(1).reshape(-1, 1)
                # per-action codebooks: the quantisation error is part of the emission (a frame
                # far from every centroid of this action's codebook is unlikely under it);
                # isotropic Gaussian around the centroid, variance = mean error per dimension
                distortion = (float(d2.min(1).mean() / Z.shape[1]) if shared is None else None)
                h = hmm.CategoricalHMM(self.n_states, n_features=self.n_symbols,
                                       n_iter=self.n_iter, random_state=rs, init_params="ste")
                h.fit(sym, lengths)
                B = _floor(h.emissionprob_, 1e-3)
                post = h.predict_proba(sym, lengths)
                m = ActionModel(action, feats, mu, sd, _floor(h.startprob_, 1e-6),
                                _floor(h.transmat_, 1e-4), _floor(post.mean(0), 1e-6),
                                codebook=centers, emissionprob=B, distortion=distortion)
            else:
                h = hmm.GaussianHMM(self.n_states, covariance_type="diag", n_iter=self.n_iter,
                                    random_state=rs, init_params="stmc", min_covar=1e-3)
                h.fit(Z, lengths)
                _repair_dead_states(h, Z)
                post = h.predict_proba(Z, lengths)
                var = np.stack([np.diag(c) for c in h.covars_])
                m = ActionModel(action, feats, mu, sd, _floor(h.startprob_, 1e-6),
                                _floor(h.transmat_, 1e-4), _floor(post.mean(0), 1e-6),
                                means=h.means_.copy(), variances=np.maximum(var, 1e-3))
            self.models.append(m)
        if self.has_background:   # the threshold model goes last
            self.models.append(self.models.pop(list(segments).index(NOT_DETECTED)))
        self._calibrate(calib)
        return self

    def _features_for(self, action: str, n_features: int) -> tuple[int, ...]:
        f = self.features
        if isinstance(f, dict):
            if action not in f:
                raise ValueError(f"no features selected for action {action!r}")
            f = f[action]
        return tuple(range(n_features)) if f is None else tuple(int(i) for i in f)

    def _calibrate(self, segments: dict[str, list[np.ndarray]]) -> None:
        """Per-model "not detected" threshold and the softmax temperature, from the training
        windows of each action."""
        scores, truth = [], []
        for action, segs in segments.items():
            j = self.actions.index(action)
            for s in segs:
                ll = self.score_windows(np.asarray(s, float))
                scores.append(ll)
                truth.extend([j] * len(ll))
        S = np.concatenate(scores)
        truth = np.asarray(truth)
        for j, m in enumerate(self.models[:self.n_actions]):
            m.threshold = float(np.quantile(S[truth == j, j], self.quantile))
        self.temperature = self._fit_temperature(S[:, :self.n_actions], truth)

    def calibrate_temperature(self, segments: dict[str, list[np.ndarray]]) -> float:
        """Refit the softmax temperature on held-out executions (``segments``: action → feature
        arrays). Fitted on the training windows themselves it is overconfident: there the true
        model wins by many nats, which it does not on data it was not trained on."""
        scores, truth = [], []
        for action, segs in segments.items():
            if action not in self.actions:
                continue
            j = self.actions.index(action)
            for s in segs:
                if len(s) >= self.window:
                    ll = self.score_windows(np.asarray(s, float))
                    scores.append(ll)
                    truth.extend([j] * len(ll))
        if not scores:
            raise ValueError("no held-out execution is at least one window long")
        self.temperature = self._fit_temperature(np.concatenate(scores)[:, :self.n_actions],
                                                 np.asarray(truth))
        return self.temperature

    @staticmethod
    def _fit_temperature(R: np.ndarray, truth: np.ndarray) -> float:
        best, best_nll = 1.0, np.inf
        for tau in np.geomspace(0.05, 50, 61):
            z = R / tau
            z = z - z.max(1, keepdims=True)
            nll = -(z[np.arange(len(z)), truth] - np.log(np.exp(z).sum(1))).mean()
            if nll < best_nll:
                best, best_nll = float(tau), nll
        return best

    # --- scoring ---------------------------------------------------------------------------------
    def emission_log(self, X: np.ndarray) -> np.ndarray:
        """(T, M, S) per-frame emission log-probabilities of every model."""
        return np.stack([m.emission_log(X) for m in self.models], 1)

    def score_windows(self, X: np.ndarray) -> np.ndarray:
        """(T − window + 1, M) log P(ψ_a | λ_j) of every window (row n = frames n … n+W−1);
        the threshold model's, if there is one, is the last column."""
        self._check_fitted()
        X = np.asarray(X, float)
        return windowed_forward(self.emission_log(X), self._start, self._trans, self.window)

    def detected(self, scores: np.ndarray) -> np.ndarray:
        """(N,) whether an action is under way. With a threshold model (Lee & Kim's spotting):
        the best action model beats it. Without one: some action model scores above its own
        threshold (3.3.2: "not detected" when all are very small). The per-model thresholds are
        not used when there is a threshold model: calibrated on the training subject, they
        rejected most windows of a test subject's screwing whose best action model beat the
        threshold model by 80 nats (measured, PAD actions, subject 2)."""
        S = np.asarray(scores)
        A = self.n_actions
        if self.has_background:
            return S[..., :A].max(-1) > S[..., A]
        return (S[..., :A] >= self._thr).any(-1)

    def likelihoods(self, scores: np.ndarray) -> np.ndarray:
        """P(ψ_a | λ_j) normalised over the actions (softmax with the calibrated temperature)."""
        z = np.asarray(scores)[..., :self.n_actions] / self.temperature
        z = z - z.max(-1, keepdims=True)
        e = np.exp(z)
        return e / e.sum(-1, keepdims=True)

    def decide(self, scores: np.ndarray) -> np.ndarray:
        """(N,) index of the best action model, −1 where not detected."""
        S = np.asarray(scores)
        return np.where(self.detected(S), S[..., :self.n_actions].argmax(-1), -1)

    def sequence_scores(self, X: np.ndarray, scoring: str = "windows") -> np.ndarray:
        """(n_actions,) the score of an isolated sequence under each action model: the mean
        log-likelihood of its sliding windows (``"windows"``, the online recognizer's view; the
        sequence must be a window long) or the whole sequence's log-likelihood from the start
        distribution (``"sequence"``, any length)."""
        self._check_fitted()
        X = np.asarray(X, float)
        if scoring == "windows":
            if len(X) < self.window:
                raise ValueError(f"a sequence of {len(X)} frames is shorter than a window "
                                 f"({self.window})")
            return self.score_windows(X).mean(0)[:self.n_actions]
        if scoring == "sequence":
            if len(X) == 0:
                raise ValueError("an empty sequence has no likelihood")
            start = np.stack([m.startprob for m in self.models])
            return windowed_forward(self.emission_log(X), start, self._trans,
                                    len(X))[0][:self.n_actions]
        raise ValueError(f"scoring must be 'windows' or 'sequence', got {scoring!r}")

    def online(self) -> "OnlineScorer":
        return OnlineScorer(self)

    @property
    def _start(self):
        return np.stack([m.window_start for m in self.models])

    @property
    def _trans(self):
        return np.stack([m.transmat for m in self.models])

    @property
    def _thr(self):
        return np.array([m.threshold for m in self.models[:self.n_actions]])

    def _check_fitted(self):
        if not self.models:
            raise RuntimeError("the action HMMs are not fitted (call fit or load)")

    # --- files -----------------------------------------------------------------------------------
    def save(self, path: str | Path, **meta) -> None:
        """One ``.npz`` with a JSON header: format, version, actions, settings, ``meta``."""
        self._check_fitted()
        header = {"format": FORMAT, "version": FORMAT_VERSION, "emission": self.emission,
                  "n_states": self.n_states, "n_symbols": self.n_symbols, "window": self.window,
                  "temperature": self.temperature, "quantile": self.quantile,
                  "background": self.has_background,
                  "models": [{"action": m.action, "features": list(m.features),
                              "threshold": m.threshold, "distortion": m.distortion}
                             for m in self.models],
                  "meta": {**self.meta, **meta}}
        arrays = {}
        for j, m in enumerate(self.models):
            for k in ("mu", "sd", "startprob", "transmat", "window_start", "codebook",
                      "emissionprob", "means", "variances"):
                v = getattr(m, k)
                if v is not None:
                    arrays[f"{j}.{k}"] = v
        with open(path, "wb") as fh:
            np.savez(fh, header=np.frombuffer(json.dumps(header).encode(), np.uint8), **arrays)

    @classmethod
    def load(cls, path: str | Path, expect_features: int | None = None) -> "ActionHMMs":
        """Load a model file; a missing, foreign or mismatched file raises ``ModelFileError``
        naming the file and what does not match."""
        path = Path(path)
        if not path.is_file():
            raise ModelFileError(f"{path}: no such model file")
        try:
            with np.load(path, allow_pickle=False) as z:
                header = json.loads(bytes(z["header"]).decode())
                arrays = {k: z[k] for k in z.files if k != "header"}
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile,
                json.JSONDecodeError) as e:
            raise ModelFileError(f"{path}: not a PAD action-HMM file ({e})") from None
        if header.get("format") != FORMAT:
            raise ModelFileError(f"{path}: format is {header.get('format')!r}, expected {FORMAT!r}")
        if header.get("version") != FORMAT_VERSION:
            raise ModelFileError(f"{path}: format version {header.get('version')} is not "
                                 f"{FORMAT_VERSION}")
        self = cls(header["n_states"], header["n_symbols"], header["window"], header["emission"],
                   quantile=header["quantile"])
        self.temperature = header["temperature"]
        self.has_background = bool(header.get("background", False))
        self.meta = header.get("meta", {})
        for j, mh in enumerate(header["models"]):
            get = lambda k: arrays.get(f"{j}.{k}")  # noqa: E731
            m = ActionModel(mh["action"], tuple(mh["features"]), get("mu"), get("sd"),
                            get("startprob"), get("transmat"), get("window_start"),
                            get("codebook"), get("emissionprob"), get("means"), get("variances"),
                            mh["distortion"], mh["threshold"])
            if expect_features is not None and max(m.features) >= expect_features:
                raise ModelFileError(f"{path}: model {m.action!r} uses feature {max(m.features)}"
                                     f" but frames have {expect_features} features")
            self.models.append(m)
        return self


class ActionHMMEnsemble:
    """``n_models`` banks of one setting, fitted by EM from as many seeds; a sequence scores under
    an action the sum of its members' log-likelihoods (a product of experts). EM from a single
    start is a lottery on small real data: one setting trained with seeds 0–4 scored 0.80–0.90
    on UTKinect's test subjects, and which of two near-tied settings cross-validation prefers
    moved with it. No library offers this for HMMs (hmmlearn keeps one start), so it is a loop.
    Members are seeded ``seed · n_models + i``, so ensembles of different seeds share none."""

    def __init__(self, n_models: int = 5, seed: int = 0, **bank_params):
        if n_models < 1:
            raise ValueError(f"n_models must be ≥ 1, got {n_models}")
        self.n_models, self.seed, self.bank_params = n_models, seed, bank_params
        self.banks: list[ActionHMMs] = []

    def fit(self, segments: dict[str, list[np.ndarray]],
            background: list[np.ndarray] | None = None) -> "ActionHMMEnsemble":
        self.banks = [ActionHMMs(seed=(self.seed * self.n_models + i) % 2 ** 32, **self.bank_params)
                      .fit(segments, background) for i in range(self.n_models)]
        return self

    @property
    def actions(self) -> tuple[str, ...]:
        return self._first.actions

    @property
    def window(self) -> int:
        return self._first.window

    @property
    def _first(self) -> ActionHMMs:
        if not self.banks:
            raise RuntimeError("the ensemble is not fitted (call fit)")
        return self.banks[0]

    def sequence_scores(self, X: np.ndarray, scoring: str = "windows") -> np.ndarray:
        """(n_actions,) Σ over the members of :meth:`ActionHMMs.sequence_scores`."""
        self._first                      # raises when not fitted
        return np.sum([b.sequence_scores(X, scoring) for b in self.banks], 0)


class ModelFileError(ValueError):
    """A model file that is missing, not ours, or does not match what it is used with."""


class OnlineScorer:
    """Sliding-window scoring of a live stream, one feature frame at a time (window 15, step 1).

    Each :meth:`push` returns the log-likelihoods (as :meth:`ActionHMMs.score_windows`) of the
    window ending at that frame, ``None`` until the window is full.

    With discrete emissions and a shared codebook, a window's likelihood is a product of matrices,
    L = (π ∘ b(o_1))ᵀ · G(o_2) ⋯ G(o_W) · 1 with G(o) = A · diag(b(o)), and matrix products are
    associative, so the product over a sliding window is kept with the two-stack queue of
    sliding-window aggregation: one batched 10×10 product per frame (plus one per frame amortised
    when the queue turns over) instead of a 15-step forward pass. Fifteen frames of probabilities
    ≥ 10⁻⁴ stay far from float64's underflow, so no rescaling is needed. Other models (Gaussian,
    per-action codebooks) run the scaled forward pass over the kept window.
    """

    def __init__(self, bank: ActionHMMs):
        bank._check_fitted()
        self.bank = bank
        self.W = bank.window
        ms = bank.models
        self.M = len(ms)
        self.S = ms[0].transmat.shape[0]
        self._start = bank._start
        self._trans = np.ascontiguousarray(bank._trans)
        self._shared = (all(m.discrete and m.distortion is None for m in ms)
                        and all(m.features == ms[0].features and
                                np.array_equal(m.codebook, ms[0].codebook) for m in ms))
        if self._shared:
            m0 = ms[0]
            self._feat, self._mu, self._sd, self._cb = (np.array(m0.features), m0.mu, m0.sd,
                                                        m0.codebook)
            B = np.stack([m.emissionprob for m in ms])                 # (M, S, K)
            self._u = np.moveaxis(self._start[:, :, None] * B, 2, 0)   # (K, M, S) π ∘ b(o)
            self._G = np.moveaxis(self._trans[:, :, :, None] * B[:, None, :, :], 3, 0)
            self._G = np.ascontiguousarray(self._G)                   # (K, M, S, S)
        self.reset()

    def reset(self) -> None:
        self._n = 0
        self._syms: list[int] = []
        self._back: list[int] = []                 # symbols pushed since the last turn-over
        self._back_agg = None                      # product of their G matrices
        self._front: list[np.ndarray] = []         # suffix products, oldest first (stack top = -1)
        self._E = np.ones((self.W, self.M, self.S))
        self._off = np.zeros((self.W, self.M))

    def push(self, x: np.ndarray) -> np.ndarray | None:
        x = np.asarray(x, float)
        if not self._shared:
            return self._push_forward(x)
        z = (x[self._feat] - self._mu) / self._sd
        o = int(((self._cb - z) ** 2).sum(1).argmin())
        self._syms.append(o)
        if len(self._syms) > self.W:
            self._syms.pop(0)
            self._pop()
        n = len(self._syms)
        if n >= 2:   # the window's G factors are those of its 2nd … last frames
            g = self._G[o]
            self._back.append(o)
            self._back_agg = g if self._back_agg is None else np.matmul(self._back_agg, g)
        if n < self.W:
            return None
        v = self._u[self._syms[0]]                                   # (M, S)
        if self._front:
            v = np.matmul(v[:, None, :], self._front[-1])[:, 0, :]
        if self._back_agg is not None:
            v = np.matmul(v[:, None, :], self._back_agg)[:, 0, :]
        return np.log(v.sum(1))

    def _pop(self) -> None:
        """Drop the oldest G factor of the queue (the new window's first frame enters as u)."""
        if not self._front:   # turn over: the back stack becomes suffix products
            acc = None
            for o in reversed(self._back):
                acc = self._G[o] if acc is None else np.matmul(self._G[o], acc)
                self._front.append(acc)
            self._back, self._back_agg = [], None
        self._front.pop()

    def _push_forward(self, x: np.ndarray) -> np.ndarray | None:
        i = self._n % self.W
        el = np.stack([m.emission_log(x[None])[0] for m in self.bank.models])
        o = el.max(-1)
        self._E[i] = np.exp(el - o[:, None])
        self._off[i] = o
        self._n += 1
        if self._n < self.W:
            return None
        first = self._n % self.W
        alpha = self._start * self._E[first]
        c = alpha.sum(1)
        ll = np.log(c) + self._off.sum(0)
        alpha /= c[:, None]
        for k in range(1, self.W):
            alpha = np.matmul(alpha[:, None, :], self._trans)[:, 0, :] * self._E[(first + k) % self.W]
            c = alpha.sum(1)
            ll += np.log(c)
            alpha /= c[:, None]
        return ll


def _repair_dead_states(h, Z: np.ndarray) -> None:
    """A state that EM left with no data has NaN parameters in hmmlearn (0/0); give it the data's
    mean and spread and make it nearly unreachable, so that the model stays usable."""
    bad = ~np.isfinite(h.means_).all(1)
    if not bad.any() and np.isfinite(h.transmat_).all() and np.isfinite(h.startprob_).all():
        return
    means = h.means_.copy()
    means[bad] = Z.mean(0)
    cov = np.stack([np.diag(c) for c in h.covars_])
    cov[bad] = Z.var(0) + 1e-3
    cov = np.where(np.isfinite(cov), cov, 1.0)
    A = np.where(np.isfinite(h.transmat_), h.transmat_, 0.0)
    A[:, bad] = 0.0
    A = _floor(A, 1e-6)
    pi = _floor(np.where(np.isfinite(h.startprob_) & ~bad, h.startprob_, 0.0), 1e-6)
    h.means_, h.covars_, h.transmat_, h.startprob_ = means, cov, A, pi


def _floor(p: np.ndarray, eps: float) -> np.ndarray:
    """Add a small floor to a probability vector/matrix and renormalise its last axis, so that a
    symbol or transition unseen in training costs much but is not impossible."""
    q = np.asarray(p, float) + eps
    return q / q.sum(-1, keepdims=True)
