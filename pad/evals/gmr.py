"""``pad eval gmr``: GMM/GMR (Eq. 2.3–2.9) on the real handwritten letters (pbdlib's letters2d)
and on reaching demonstrations that converge on one goal (Fig. 2.5), checked against the
independent ``gmr`` package on the same mixtures; pictures like Figs. 6.10/6.11 (demonstrations,
the GMM, the generalised trajectory with its ±2σ band).

Figures per data set: the GMR mean's RMS distance to the demonstrations' pointwise mean, the
demonstrations' own RMS spread about it (the mean should sit well inside), the band's width at
start, middle and end, and the largest difference to ``gmr``'s conditional mean.
"""
from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Callable

import numpy as np

from pad.core.gmr import TrajectoryGMR

Progress = Callable[[str], None]


def reaching_demos(seed: int, n: int = 10, steps: int = 100) -> np.ndarray:
    """Hand-to-goal reaches from starts spread by 10 cm, ending within 2 mm (Fig. 2.5)."""
    rng = np.random.default_rng([seed, 2])
    t = np.linspace(0, 1, steps)[:, None]
    s = 3 * t ** 2 - 2 * t ** 3            # a smooth, minimum-jerk-like profile
    goal = np.array([0.40, 0.10, 0.20])
    return np.stack([a + (goal - a) * s + rng.normal(0, 0.002, (steps, 3))
                     for a in goal + rng.normal(0, 0.10, (n, 3))])


def _check_against_gmr(m: TrajectoryGMR) -> float | None:
    try:
        import gmr
    except ImportError:
        return None
    ref = gmr.GMM(n_components=m.n_components, priors=m.priors_, means=m.means_,
                  covariances=m.covariances_)
    t = np.linspace(0, 1, m.demos_.shape[1])[:, None]
    return float(np.abs(ref.predict(np.array([0]), t) - m.predict()[0]).max())


def _figures(m: TrajectoryGMR) -> dict:
    X = m.demos_
    mean, cov = m.predict()
    ref = X.mean(0)
    band = np.sqrt(np.trace(cov, axis1=1, axis2=2))
    T = len(mean)
    return {"demonstrations": int(len(X)), "steps": int(T), "components": m.n_components,
            "rms_to_demo_mean": round(float(np.sqrt(((mean - ref) ** 2).sum(1).mean())), 5),
            "demo_spread_rms": round(float(np.sqrt(((X - ref) ** 2).sum(2).mean())), 5),
            "sigma_start_mid_end": [round(float(band[i]), 5) for i in (0, T // 2, T - 1)],
            "max_diff_to_gmr_package": _check_against_gmr(m), "converged": m.converged_}


def plot(m: TrajectoryGMR, title: str, path: Path, labels=("x", "y", "z")) -> Path:
    """Per dimension: the demonstrations (left), the GMM's components over time (middle, ±2σ
    ellipses), the generalised trajectory with its ±2σ band (right) — Figs. 6.10, 6.11."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Ellipse

    X = m.demos_
    T, d = X.shape[1], X.shape[2]
    t = np.linspace(0, 1, T)
    mean, cov = m.predict()
    fig, axes = plt.subplots(d, 3, figsize=(10, 2.3 * d), dpi=100, squeeze=False)
    for j in range(d):
        a0, a1, a2 = axes[j]
        for x in X:
            a0.plot(t, x[:, j], color="0.5", lw=0.8)
            a1.plot(t, x[:, j], color="0.8", lw=0.6)
        for k in range(m.n_components):
            S = m.covariances_[k][np.ix_([0, j + 1], [0, j + 1])]
            w, V = np.linalg.eigh(S)
            ang = np.degrees(np.arctan2(V[1, 1], V[0, 1]))
            a1.add_patch(Ellipse((m.means_[k, 0], m.means_[k, j + 1]), 4 * np.sqrt(w[1]),
                                 4 * np.sqrt(max(w[0], 0)), angle=ang, alpha=0.35,
                                 color="tab:blue"))
        s = 2 * np.sqrt(cov[:, j, j])
        a2.fill_between(t, mean[:, j] - s, mean[:, j] + s, color="tab:orange", alpha=0.3)
        a2.plot(t, mean[:, j], color="tab:orange")
        for a, name in ((a0, "demonstrations"), (a1, "GMM"), (a2, "GMR ±2σ")):
            a.set_ylabel(labels[j] if j < len(labels) else f"x{j}")
            if j == 0:
                a.set_title(name)
        a2.set_ylim(*a0.get_ylim())
    for a in axes[-1]:
        a.set_xlabel("normalised time")
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def _letter(f: Path) -> np.ndarray:
    """A letters2d file's demonstrations ``x`` (N, T, 2), or a ValueError naming the file."""
    try:
        with np.load(f, allow_pickle=False) as z:
            X = np.asarray(z["x"], float)
    except KeyError:
        raise ValueError(f"{f}: no array 'x' in it (letters2d files hold x: demonstrations × "
                         "time × 2)") from None
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as e:
        raise ValueError(f"{f}: not a readable .npz ({str(e) or type(e).__name__})"[:300]) from None
    if X.ndim != 3 or X.shape[-1] != 2:
        raise ValueError(f"{f}: x has shape {X.shape}, expected demonstrations × time × 2")
    return X


def evaluate_gmr(letters_path: str | None, letters: list[str], components: int, seed: int,
                 out: Path, progress: Progress | None = None) -> dict:
    sets: list[tuple[str, np.ndarray, int, tuple]] = [
        ("reaching (Fig. 2.5)", reaching_demos(seed), 3, ("x", "y", "z"))]
    if letters_path is not None:
        root = Path(letters_path)
        for L in letters:
            f = root / f"{L}.npz"
            if not f.is_file():
                raise ValueError(f"{f}: no such letter file (letters2d holds A.npz … Z.npz)")
            X = _letter(f)
            if components > X.shape[1]:
                raise ValueError(f"--components {components}: {f}'s demonstrations have "
                                 f"{X.shape[1]} time steps, and a GMM over time takes at most "
                                 "one component a step")
            sets.append((f"letter {L}", X, components, ("x", "y")))
    res, pngs = {}, []
    for i, (name, X, K, labels) in enumerate(sets):
        if progress:
            progress(f"{i + 1}/{len(sets)}: {name}")
        m = TrajectoryGMR(K, variance="calinon", seed=seed).fit(X)
        res[name] = _figures(m)
        slug = name.split(" (")[0].replace(" ", "-")
        pngs.append(str(plot(m, f"{name}: {len(X)} demonstrations, GMM of {K}", out /
                             f"gmr-{slug}.png", labels)))
    return {"sets": res, "png": pngs, "seed": seed, "variance": "calinon (Eq. 2.9)"}
