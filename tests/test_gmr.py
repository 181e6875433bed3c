"""core.gmr: GMM/GMR of Eq. 2.3–2.9 — checked against the independent ``gmr`` package on the same
mixture, and on the real handwritten letters of ../shared/data/letters2d."""
import numpy as np
import pytest

from pad.core.gmr import TrajectoryGMR, normalise_length


def _demos(rng, n=8, T=120):
    t = np.linspace(0, 1, T)
    return np.stack([np.stack([np.sin(np.pi * t) + rng.normal(0, 0.02) * (1 - t),
                               t ** 2 + rng.normal(0, 0.03) * (1 - t)], 1) for _ in range(n)])


def test_normalise_length():
    x = np.stack([np.arange(7.0), np.arange(7.0) ** 2], 1)
    y = normalise_length(x, 13)
    assert y.shape == (13, 2) and np.allclose(y[[0, -1]], x[[0, -1]])
    with pytest.raises(ValueError, match="at least 2"):
        normalise_length(x[:1], 5)


def test_gmr_matches_the_gmr_package_and_is_seeded():
    gmr = pytest.importorskip("gmr")
    X = _demos(np.random.default_rng(0))
    for variance in ("calinon", "total"):
        m = TrajectoryGMR(4, variance=variance, seed=3).fit(X)
        mean, cov = m.predict()
        ref = gmr.GMM(n_components=4, priors=m.priors_, means=m.means_,
                      covariances=m.covariances_)
        t = np.linspace(0, 1, X.shape[1])[:, None]
        assert np.abs(ref.predict(np.array([0]), t) - mean).max() < 1e-9
        if variance == "total":   # gmr's conditional mixture, its covariance by total variance
            for j in (0, 40, 119):
                c = ref.condition(np.array([0]), t[j])
                mu = c.priors @ c.means
                tot = sum(w * (S + np.outer(u, u)) for w, u, S in
                          zip(c.priors, c.means, c.covariances)) - np.outer(mu, mu)
                assert np.abs(tot - cov[j]).max() < 1e-12
        assert (np.linalg.eigvalsh(cov) > 0).all()
    a = TrajectoryGMR(4, seed=3).fit(X).predict()[0]
    assert np.array_equal(a, TrajectoryGMR(4, seed=3).fit(X).predict()[0])


def test_constraints_tight_where_demonstrations_agree():
    """Fig. 2.5: demonstrations converging to one goal give a variance large at the start and
    small at the end."""
    rng = np.random.default_rng(1)
    t = np.linspace(0, 1, 100)[:, None]
    goal = np.array([0.4, 0.1, 0.2])
    reach = np.stack([s + (goal - s) * t + rng.normal(0, 0.002, (100, 3))
                      for s in goal + rng.normal(0, 0.1, (10, 3))])
    m = TrajectoryGMR(3).fit(reach)
    mean, cov = m.predict()
    assert np.linalg.norm(mean[-1] - goal) < 0.005
    # (Σ̂_k of Eq. 2.7 does not depend on t: with 3 components the band narrows in stages)
    tr = [np.trace(cov[i]) for i in (0, 25, 50, 75, 99)]
    assert all(a > b for a, b in zip(tr, tr[1:])) and tr[0] > 5 * tr[-1]
    with pytest.raises(ValueError, match="variance"):
        TrajectoryGMR(3, variance="nope")
    with pytest.raises(ValueError, match="101 components for demonstrations of 100 time steps"):
        TrajectoryGMR(101).fit(reach)


def test_letters_regression_follows_the_demonstrations(shared_data):
    """On the real handwritten letters: the GMR mean stays within the demonstrations' spread."""
    for letter in ("A", "S", "W"):
        X = np.load(shared_data / "letters2d" / f"{letter}.npz")["x"]
        m = TrajectoryGMR(8, variance="total", seed=0).fit(X)
        mean, cov = m.predict()
        spread = np.sqrt(((X - X.mean(0)) ** 2).sum(2)).mean()
        err = np.sqrt(((mean - X.mean(0)) ** 2).sum(1)).mean()
        assert err < spread, (letter, err, spread)


def test_pad_eval_gmr_json_and_pictures(tmp_path, shared_data):
    import json

    from .conftest import run_pad

    r = run_pad("eval", "gmr", "--letters-path", str(shared_data / "letters2d"), "--letters",
                "A", "--out", str(tmp_path), "--json")
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout.strip().splitlines()[-1])
    reach = res["sets"]["reaching (Fig. 2.5)"]
    assert reach["sigma_start_mid_end"][0] > 5 * reach["sigma_start_mid_end"][2]
    assert res["sets"]["letter A"]["max_diff_to_gmr_package"] < 1e-9
    assert all((tmp_path / p).is_file() for p in ("gmr-reaching.png", "gmr-letter-A.png"))
    bad = run_pad("eval", "gmr", "--letters-path", str(tmp_path), "--letters", "A")
    assert bad.returncode != 0 and "no such letter file" in bad.stderr
    assert "Traceback" not in bad.stderr
