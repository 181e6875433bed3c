"""``pad eval skeleton-real``: the low-level recognizer on real Kinect recordings (3.4, Table 3.7).

As the dissertation did for MSRDailyActivity3D: joint angles computed from the skeleton's joint
positions (:func:`pad.core.kinect.arm_angles`: shoulder roll/pitch and elbow roll/yaw of both arms),
one HMM per action, no object context and no sequential constraints; cross-subject split, odd
subjects train and even subjects test. UTKinect's actions involve the whole body (walk, sit down,
stand up, pick up, carry, throw, push, pull, wave, clap), so besides the 8 arm angles the features
carry what the same skeleton says about the legs and trunk: knee angles, trunk lean, and the
hip centre's height and forward motion relative to the first frame of the sequence (the arm-only
variant is reported too). Each labelled action is an isolated sequence; it is classified either
by the model with the highest mean log-likelihood over its sliding windows (window 15, step 1; the
online recognizer's view) or by the whole sequence's likelihood.

Rows: the dissertation's setting (10 states, 8 symbols, windows) as is, and a setting chosen by
leave-one-subject-out cross-validation *on the training subjects only* (states, symbols, scoring,
and whether each feature's rate of change is added: :func:`with_deltas`) and then tested once
on the test subjects — the test subjects never choose anything. In the cross-validated setting,
in the cross-validation and in its test alike, each action model is an ensemble of
:data:`ENSEMBLE` EM runs (:class:`pad.core.hmm.ActionHMMEnsemble`): with one run, EM's start
moved the test figure by ±0.05 and which near-tied setting won the cross-validation with it.
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Callable

import numpy as np

from pad.core.hmm import ActionHMMEnsemble, ActionHMMs
from pad.core.parallel import process_map
from pad.core.kinect import arm_angles, torso_frame
from pad.core.skeleton_io import SkeletonFileError, read, read_utkinect_labels

from . import report

RATE_HZ = 15.0     # resampling rate of the irregular frame ids (UTKinect's nominal 30 fps / 2)
FPS = 30.0
HIP_L, KNEE_L, ANKLE_L, HIP_R, KNEE_R, ANKLE_R = 12, 13, 14, 16, 17, 18


def _angle(a, b, c):
    u, v = a - b, c - b
    cos = (u * v).sum(-1) / np.maximum(np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1), 1e-9)
    return np.arccos(np.clip(cos, -1, 1))


def body_features(joints: np.ndarray, arms_only: bool = False) -> np.ndarray:
    """(T, 8) arm angles, or (T, 13) with knee angles, trunk lean and hip-centre motion."""
    a = arm_angles(joints)
    if arms_only:
        return a
    fwd, lat, up = torso_frame(joints)
    knees = np.stack([_angle(joints[:, HIP_L], joints[:, KNEE_L], joints[:, ANKLE_L]),
                      _angle(joints[:, HIP_R], joints[:, KNEE_R], joints[:, ANKLE_R])], -1)
    lean = np.arccos(np.clip(up[:, 1], -1, 1))[:, None]      # camera y is up (Kinect SDK)
    hip = joints[:, 0] - joints[0, 0]
    return np.hstack([a, knees, lean, hip[:, 1:2], hip[:, 2:3]])


def resample(frame_ids: np.ndarray, X: np.ndarray, rate: float = RATE_HZ) -> np.ndarray:
    """Linear interpolation of ``X`` from irregular frame ids onto a regular ``rate`` grid."""
    t = (frame_ids - frame_ids[0]) / FPS
    grid = np.arange(0.0, t[-1] + 1e-9, 1.0 / rate)
    return np.stack([np.interp(grid, t, X[:, j]) for j in range(X.shape[1])], -1)


def with_deltas(X: np.ndarray, rate: float = RATE_HZ) -> np.ndarray:
    """(T, F) features → (T, 2F): each with its rate of change [unit/s] (central differences) —
    the delta features of speech HMMs: a push and a pull pass through the same postures in
    opposite orders, which a discrete HMM on postures alone tells apart only by its
    transitions."""
    return np.hstack([X, np.gradient(X, axis=0) * rate]) if len(X) > 1 else np.hstack([X, 0 * X])


def load_utkinect(path: Path, arms_only: bool = False) -> list[tuple[int, str, np.ndarray]]:
    """(subject number, action, (T, F) features) of every labelled action in UTKinect."""
    labels_file = path / "actionLabel.txt"
    if not labels_file.is_file():
        raise SkeletonFileError(f"{labels_file}: no such file (is {path} the UTKinect folder?)")
    labels = read_utkinect_labels(labels_file)
    out = []
    for seq_name, actions in sorted(labels.items()):
        f = path / f"joints_{seq_name}.txt"
        seq = read(f, "utkinect")
        subject = int(re.match(r"s(\d+)", seq_name).group(1))
        for action, rng in actions.items():
            if rng is None:
                continue
            m = (seq.frame_ids >= rng[0]) & (seq.frame_ids <= rng[1])
            if m.sum() < 4:
                continue
            X = body_features(seq.joints[m], arms_only)
            out.append((subject, action, resample(seq.frame_ids[m], X)))
    if not out:
        raise SkeletonFileError(f"{path}: no labelled actions found")
    return out


def classify(model: ActionHMMs | ActionHMMEnsemble, X: np.ndarray,
             scoring: str = "windows") -> int:
    """Index of the best model for an isolated sequence (−1, not detected, if it is shorter
    than a window and scored by its windows; a whole-sequence likelihood needs no window)."""
    if scoring == "windows" and len(X) < model.window:
        return -1
    return int(model.sequence_scores(X, scoring).argmax())


#: the cross-validation grid: states, symbols (the codebook: 8 is the dissertation's, for
#: 8 arm angles; 13 body features and their deltas may want more), scoring, delta features
GRID = [(s, k, sc, d) for d in (False, True) for s in (5, 10) for k in (8, 16, 32, 64)
        for sc in ("windows", "sequence")]
#: EM runs per model in the cross-validated setting (:class:`ActionHMMEnsemble`)
ENSEMBLE = 5


def _fit(train, n_states, n_symbols, emission, seed, n_models: int = 1) -> ActionHMMEnsemble:
    """``n_models`` EM runs per action (one: a single bank, seeded ``seed``)."""
    return ActionHMMEnsemble(n_models, seed, n_states=n_states, n_symbols=n_symbols,
                             emission=emission, n_iter=30).fit(
        {a: [x for x in v if len(x) >= 15] for a, v in train.items()})


def _cols(X: np.ndarray, deltas: bool) -> np.ndarray:
    """The features of a (T, 2F) ``with_deltas`` array: all, or the first F (no deltas)."""
    return X if deltas else X[:, :X.shape[1] // 2]


def _cv_score(job) -> float:
    """Leave-one-subject-out accuracy of grid point ``g`` over the training (odd) subjects."""
    data, actions, g, emission, seed, n_models = job
    accs = []
    for held in sorted({s for s, _, _ in data if s % 2 == 1}):
        tr = {a: [_cols(x, g[3]) for s, b, x in data if b == a and s % 2 == 1 and s != held]
              for a in actions}
        model = _fit(tr, g[0], g[1], emission, seed, n_models)
        te = [(b, _cols(x, g[3])) for s, b, x in data if s == held]
        accs.append(np.mean([classify(model, x, g[2]) == model.actions.index(b)
                             for b, x in te]))
    return float(np.mean(accs))


def choose_by_cv(data, actions, emission, seed, progress, n_models: int = ENSEMBLE,
                 workers: int | None = None) -> tuple[tuple, dict]:
    """Leave-one-subject-out over the training (odd) subjects: the grid point with the best
    mean accuracy; grid points on ``workers`` processes (default one per core; each result is
    what one process alone gives, and k-means runs on one thread in each)."""
    grid = [g for g in GRID if emission != "gaussian" or g[1] == GRID[0][1]]
    accs = process_map(_cv_score, [(data, actions, g, emission, seed, n_models) for g in grid],
                       workers, lambda d, n: progress(f"cross-validation {d}/{n}"))
    scores = dict(zip(grid, accs))
    best = max(scores, key=scores.get)   # the first of equals: the simpler, without deltas
    return best, {f"{s} states, {k} symbols, {sc}{', deltas' if d else ''}": round(v, 3)
                  for (s, k, sc, d), v in scores.items()}


def evaluate(path: str | Path, dataset: str = "utkinect", seed: int = 0,
             progress: Callable[[str], None] = lambda s: None) -> dict:
    if dataset != "utkinect":
        raise ValueError(f"dataset {dataset!r}: only 'utkinect' ships with PAD's data "
                         "(MSR Action3D files can be read with pad.core.skeleton_io)")
    path = Path(path)
    results = {}
    for variant, arms_only in (("arm angles (dissertation's features)", True),
                               ("arm + leg/trunk angles", False)):
        data = [(s, a, with_deltas(x)) for s, a, x in load_utkinect(path, arms_only)]
        actions = tuple(sorted({a for _, a, _ in data}))
        for emission in ("categorical", "gaussian"):
            settings = [((10, 8, "windows", False), "dissertation's setting", None, 1)]
            if not arms_only and emission == "categorical":
                best, cv = choose_by_cv(data, actions, emission, seed, progress)
                settings.append((best, "chosen by cross-validation on the training subjects",
                                 cv, ENSEMBLE))
            for (n_states, n_symbols, scoring, deltas), how, cv_scores, k in settings:
                progress(f"{variant}, {emission}: {n_states} states, {n_symbols} symbols"
                         f"{', deltas' if deltas else ''}")
                train = {a: [_cols(x, deltas) for s, b, x in data if b == a and s % 2 == 1]
                         for a in actions}
                test = [(b, _cols(x, deltas)) for s, b, x in data if s % 2 == 0]
                truth = [actions.index(b) for b, _ in test]
                model = _fit(train, n_states, n_symbols, emission, seed, k)
                dec = [classify(model, x, scoring) for _, x in test]
                conf = report.confusion(truth, dec, len(actions))
                row = report.summary(conf, actions)
                row.update({"n_states": n_states, "scoring": scoring, "how": how,
                            "delta_features": deltas, "em_runs_per_model": k,
                            **({"n_symbols": n_symbols} if emission == "categorical" else {}),
                            **({"cross_validation": cv_scores} if cv_scores else {})})
                results[f"{variant}, {emission} HMM, {how}"] = row
    # the headline is the setting chosen without the test subjects (by cross-validation on the
    # training ones); the highest test figure is reported beside it, named as what it is
    best = next(k for k in results if "cross-validation" in k)
    highest = max(results, key=lambda k: results[k]["mean_accuracy"])
    return {"evaluation": "skeleton-real", "dataset": dataset, "path": str(path),
            "protocol": "cross-subject: odd subjects train, even subjects test",
            "rate_hz": RATE_HZ, "results": results, "best": best,
            "best_accuracy": results[best]["mean_accuracy"],
            "highest_on_test": highest,
            "highest_on_test_accuracy": results[highest]["mean_accuracy"],
            "dissertation (Table 3.7, MSRDailyActivity3D)": {
                "Dynamic Temporal Warping": 0.54, "Actionlet Ensemble": 0.857,
                "DCSF + joint positions": 0.882, "dissertation's HMMs": 0.87}}
