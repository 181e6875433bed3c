"""The recognition core on arrays: HMM bank, fusion, Bayesian models, high-level HMM, context."""
from __future__ import annotations

import numpy as np
import pytest
from hmmlearn import hmm

from pad.core import bayes, fusion
from pad.core.context import manipulated_objects
from pad.core.features import FEATURES, GROUPS, FeatureAssembler, feature_indices, feature_stream
from pad.core.hmm import ActionHMMEnsemble, ActionHMMs, ModelFileError, windowed_forward
from pad.core.sequence import SequenceHMM, adapted_posteriors, alike_blind, product_alphabet


def _toy(rng, n=12, T=40):
    """Two 'actions' in 3-D: a slow sine in x vs a fast sine in y; background = still noise."""
    t = np.arange(T) / 20.0
    def ex(kind):
        ph = rng.uniform(0, 2 * np.pi)
        x = np.zeros((T, 3))
        if kind == "a":
            x[:, 0] = np.sin(2 * np.pi * 0.7 * t + ph)
        else:
            x[:, 1] = np.sin(2 * np.pi * 2.0 * t + ph)
        return x + rng.normal(0, 0.05, x.shape)
    segs = {"a": [ex("a") for _ in range(n)], "b": [ex("b") for _ in range(n)]}
    bg = [rng.normal(0, 0.05, (T, 3)) for _ in range(n)]
    return segs, bg, ex


@pytest.fixture(scope="module")
def toy_bank():
    rng = np.random.default_rng(0)
    segs, bg, ex = _toy(rng)
    bank = ActionHMMs(n_states=4, n_symbols=6, seed=1).fit(segs, bg)
    return bank, ex, rng


def test_windowed_forward_equals_hmmlearn_score(toy_bank):
    bank, ex, _ = toy_bank
    x = ex("a")
    S = bank.score_windows(x)
    for j, m in enumerate(bank.models):
        h = hmm.CategoricalHMM(m.transmat.shape[0], n_features=bank.n_symbols)
        h.startprob_, h.transmat_, h.emissionprob_ = m.window_start, m.transmat, m.emissionprob
        sym = m.symbols(x).reshape(-1, 1)
        for n in (0, 7, len(S) - 1):
            assert S[n, j] == pytest.approx(h.score(sym[n:n + bank.window]), abs=1e-9)


def test_gaussian_windowed_forward_equals_hmmlearn():
    rng = np.random.default_rng(2)
    segs, bg, ex = _toy(rng)
    bank = ActionHMMs(n_states=3, emission="gaussian", seed=0).fit(segs, bg)
    x = ex("b")
    S = bank.score_windows(x)
    m = bank.models[0]
    h = hmm.GaussianHMM(3, covariance_type="diag")
    h.startprob_, h.transmat_, h.means_ = m.window_start, m.transmat, m.means
    h.covars_ = m.variances
    assert S[3, 0] == pytest.approx(h.score(m.standardise(x)[3:3 + bank.window]), abs=1e-6)


def test_bank_recognises_and_spots(toy_bank):
    bank, ex, rng = toy_bank
    assert bank.actions == ("a", "b")
    for kind, j in (("a", 0), ("b", 1)):
        d = bank.decide(bank.score_windows(ex(kind)))
        assert np.mean(d == j) > 0.9
    still = rng.normal(0, 0.05, (40, 3))
    assert np.mean(bank.decide(bank.score_windows(still)) == -1) > 0.9   # threshold model
    L = bank.likelihoods(bank.score_windows(ex("a")))
    assert np.allclose(L.sum(1), 1.0) and L.shape[1] == 2


def test_online_scorer_matches_batch(toy_bank):
    bank, ex, _ = toy_bank
    x = np.vstack([ex("a"), ex("b")])
    S = bank.score_windows(x)
    on = bank.online()
    got = [on.push(f) for f in x]
    assert all(g is None for g in got[:bank.window - 1])
    assert np.allclose(np.array(got[bank.window - 1:]), S, atol=1e-9)


def test_same_seed_same_model_and_file_round_trip(toy_bank, tmp_path):
    bank, ex, _ = toy_bank
    rng = np.random.default_rng(0)
    segs, bg, _ = _toy(rng)
    again = ActionHMMs(n_states=4, n_symbols=6, seed=1).fit(segs, bg)
    x = ex("b")
    assert np.array_equal(bank.score_windows(x), again.score_windows(x))
    path = tmp_path / "hmms.npz"
    bank.save(path, trained_on="toy")
    loaded = ActionHMMs.load(path)
    assert loaded.actions == bank.actions and loaded.meta["trained_on"] == "toy"
    assert np.allclose(loaded.score_windows(x), bank.score_windows(x))


def test_model_file_errors_name_the_file(tmp_path, toy_bank):
    bank, _, _ = toy_bank
    with pytest.raises(ModelFileError, match="no such model file"):
        ActionHMMs.load(tmp_path / "missing.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(ModelFileError, match="junk.npz: not a PAD action-HMM file"):
        ActionHMMs.load(junk)
    good = tmp_path / "m.npz"
    bank.save(good)
    with pytest.raises(ModelFileError, match="uses feature 2 but frames have 2 features"):
        ActionHMMs.load(good, expect_features=2)


def test_sequence_scores_and_the_ensemble_of_em_runs(toy_bank):
    """A sequence's score: its windows' mean, or the forward pass over all of it from the start
    distribution; an ensemble's is the sum of its members', seeded seed·n + i."""
    bank, ex, _ = toy_bank
    x = ex("b")
    m = bank.models[1]
    sym = m.symbols(x).reshape(-1, 1)
    h = hmm.CategoricalHMM(m.transmat.shape[0], n_features=bank.n_symbols)
    h.startprob_, h.transmat_, h.emissionprob_ = m.window_start, m.transmat, m.emissionprob
    per_window = [h.score(sym[n:n + bank.window]) for n in range(len(x) - bank.window + 1)]
    assert bank.sequence_scores(x, "windows")[1] == pytest.approx(np.mean(per_window), abs=1e-9)
    h = hmm.CategoricalHMM(m.transmat.shape[0], n_features=bank.n_symbols)
    h.startprob_, h.transmat_, h.emissionprob_ = m.startprob, m.transmat, m.emissionprob
    assert bank.sequence_scores(x, "sequence")[1] == pytest.approx(
        h.score(m.symbols(x).reshape(-1, 1)), abs=1e-9)
    with pytest.raises(ValueError, match="scoring must be 'windows' or 'sequence'"):
        bank.sequence_scores(x, "frames")
    with pytest.raises(ValueError, match="shorter than a window"):
        bank.sequence_scores(x[:5])
    assert bank.sequence_scores(x[:5], "sequence").shape == (2,)   # any length

    segs, _, _ = _toy(np.random.default_rng(0))
    params = dict(n_states=4, n_symbols=6)
    ens = ActionHMMEnsemble(3, seed=2, **params).fit(segs)
    members = [ActionHMMs(seed=6 + i, **params).fit(segs) for i in range(3)]
    assert ens.actions == ("a", "b") and ens.window == 15
    want = np.sum([b.sequence_scores(x, "sequence") for b in members], 0)
    assert np.allclose(ens.sequence_scores(x, "sequence"), want)
    assert ens.sequence_scores(x).argmax() == 1 and ens.sequence_scores(ex("a")).argmax() == 0
    with pytest.raises(ValueError, match="n_models must be ≥ 1"):
        ActionHMMEnsemble(0)
    for unfitted in (lambda e: e.sequence_scores(x), lambda e: e.window):
        with pytest.raises(RuntimeError, match="not fitted"):
            unfitted(ActionHMMEnsemble())


def test_bank_input_errors():
    with pytest.raises(ValueError, match="emission"):
        ActionHMMs(emission="poisson")
    with pytest.raises(ValueError, match="at least 15 frames"):
        ActionHMMs().fit({"a": [np.zeros((5, 3))]})
    with pytest.raises(RuntimeError, match="not fitted"):
        ActionHMMs().score_windows(np.zeros((20, 3)))


def test_variance_ratio_selects_the_moving_feature():
    rng = np.random.default_rng(0)
    a = [np.c_[np.sin(np.linspace(0, 6, 50)), rng.normal(0, 0.01, 50), np.zeros(50)]]
    b = [np.c_[rng.normal(0, 0.01, 50), np.cos(np.linspace(0, 9, 50)), np.zeros(50)]]
    acts, rho = fusion.variance_ratio({"a": a, "b": b})
    assert np.allclose(rho.sum(0), 1.0)          # Eq. 4.3 normalises over features
    sel = fusion.select_features(rho, 0.3)
    assert [list(s) for s in sel] == [[0], [1]]


def test_confidence_index_and_decision_fusion():
    L = np.array([[[0.4, 0.3, 0.3],     # arm: unsure
                   [0.1, 0.8, 0.1],     # fingers: confident in action 1
                   [0.5, 0.25, 0.25]]])
    assert np.allclose(fusion.confidence_index(L), [[0.4, 0.8, 0.5]])
    d, g = fusion.decision_fusion(L)
    assert d.tolist() == [1] and g.tolist() == [1]


def test_object_action_model_eq_3_3_3_4():
    om = bayes.ObjectActionModel(("pour", "stir", "fill"), ("milk box", "coffee can"), alpha=0.0)
    om.fit([("pour", "milk box")] * 3 + [("stir", "milk box")] + [("fill", "coffee can")] * 2)
    assert np.allclose(om.p_a_given_o[0], [0.75, 0.25, 0.0])
    # motion alone cannot tell pour from fill; the coffee can makes it fill
    post = om.posterior(np.array([0.5, 0.0, 0.5]), np.array([0.0, 1.0]))
    assert post.argmax() == 2
    # an uncertain object is summed over (Eq. 3.4)
    assert np.allclose(om.prior(np.array([0.5, 0.5])), [0.375, 0.125, 0.5])


def test_part_tool_model_backs_off_to_the_tool_first():
    m = bayes.PartToolActionModel(("hammering", "inserting"), ("bolt", "red board"),
                                  ("hammer", None), alpha=0.0)
    m.fit([("hammering", "bolt", "hammer"), ("inserting", "bolt", None)])
    # (red board, hammer) never seen: the hammer decides (5.4.2), not the red board
    assert m.table[1, 0].argmax() == 0
    prior = m.prior(np.array([1.0, 0.0]), np.array([0.0, 1.0]))
    assert prior.argmax() == 1


def test_class_posterior_from_confusion():
    conf = np.array([[9, 1], [3, 7]])
    p = bayes.class_posterior(0, bayes.confusion_to_likelihood(conf, alpha=0.0))
    assert np.allclose(p, [0.9 / 1.2, 0.3 / 1.2])


def test_class_posterior_among_a_subset_of_the_recognizers_classes():
    """The parts (or tools) the Bayesian model knows, out of everything the object recognizer
    decides: Bayes' rule over them alone; one it has no row for gets nothing (or ``floor``)."""
    lik = bayes.confusion_to_likelihood(np.array([[8, 1, 1], [2, 6, 2], [1, 1, 8]]), alpha=0.0)
    classes = ["bolt", "nut", "drill"]
    p = bayes.class_posterior_among(1, lik, classes, ["nut", "bolt"])
    assert np.allclose(p, [0.6 / 0.7, 0.1 / 0.7])
    p = bayes.class_posterior_among(1, lik, classes, ["nut", "saw"])
    assert np.allclose(p, [1.0, 0.0])
    p = bayes.class_posterior_among(1, lik, classes, ["nut", "saw"], floor=0.5)
    assert np.allclose(p, [1.25 / 1.75, 0.5 / 1.75])   # the floor on P(O | ψ_o) over all classes


def test_sequence_hmm_corrects_with_the_habitual_order():
    states = ["pour(cup)", "stir(cup)", "drink(cup)"]
    hh = SequenceHMM(states, [0, 1, 2], alpha=0.01)
    hh.fit_transitions([["pour(cup)", "stir(cup)", "drink(cup)"]] * 10)
    # the mid level confuses pour and stir half of the time
    hh.fit_emissions([("pour(cup)", 0)] * 5 + [("pour(cup)", 1)] * 5 + [("stir(cup)", 1)] * 5
                     + [("stir(cup)", 0)] * 5 + [("drink(cup)", 2)] * 10, alpha=0.01)
    obs = [1, 1, 2]   # stir stir drink: the first must be pour
    assert hh.viterbi(obs) == [0, 1, 2]
    f = hh.filter(obs)
    assert np.allclose(f.sum(1), 1.0) and f[0].argmax() in (0, 1) and f[1].argmax() == 1
    # one step late, the first is decided by what followed it
    assert list(hh.fixed_lag(obs, 1).argmax(1)) == [0, 1, 2]


def test_alike_blind_is_chance_at_an_even_branch_and_the_routine_elsewhere():
    """After "fill" the routine goes to pour or stir half and half; pour is followed by stir,
    stir by eat. With pour and stir alike, online filtering can only guess the first of them;
    one step late, what follows tells it; the second alike step the routine decides."""
    states = ["fill", "pour", "stir", "eat"]
    hh = SequenceHMM(states, [0], alpha=1e-6).fit_transitions(
        [["fill", "pour", "stir", "eat"], ["fill", "stir", "eat"]])
    blind = alike_blind(hh, lambda s: "alike" if s in ("pour", "stir") else s)
    assert blind.observations == ("fill", "alike", "eat")
    assert np.array_equal(blind.emissionprob, [[1, 0, 0], [0, 1, 0], [0, 1, 0], [0, 0, 1]])
    assert np.array_equal(blind.transmat, hh.transmat) and blind.transmat is not hh.transmat
    obs = [blind.observation_index(x) for x in ("fill", "alike", "alike", "eat")]
    online = blind.filter(obs)
    assert np.allclose(online[1, 1:3], 0.5, atol=1e-4)       # the branch: a coin
    assert online[2].argmax() == 2                           # after an alike step: stir
    assert list(blind.fixed_lag(obs, 1).argmax(1)) == [0, 1, 2, 3]
    short = [blind.observation_index(x) for x in ("fill", "alike", "eat")]
    assert list(blind.fixed_lag(short, 1).argmax(1)) == [0, 2, 3]


def _routine_hmm(alpha: float = 0.1) -> SequenceHMM:
    """fill → pour or stir half and half; pour → stir; stir → eat → fill. Observations
    (action, object) with one object, B_h counted from a held-out subject whose low level gets
    every action right 9 times in 10."""
    states = [("fill", "bowl"), ("pour", "bowl"), ("stir", "bowl"), ("eat", "bowl")]
    hh = SequenceHMM(states, product_alphabet(("fill", "pour", "stir", "eat", ""),
                                              ("bowl", "")))
    hh.fit_transitions([[states[i] for i in (0, 1, 2, 3, 0, 2, 3)] * 20])
    held = [(s, (b[0], "bowl"), 0.9 if b == s else 0.1 / 3)
            for s in states for b in states for _ in range(10)]
    return hh.fit_factored_emissions(held, alpha=alpha)


def _draw_routine(hh: SequenceHMM, looks_like: dict, T: int, rng) -> tuple[list, list[int]]:
    """A sequence of T steps from hh's π_h, A_h, each observed as the action its state
    ``looks_like`` for this subject (soft evidence: 0.8 of the windows, the rest spread)."""
    states, path = hh.states, [int(rng.choice(len(hh.states), p=hh.startprob))]
    while len(path) < T:
        path.append(int(rng.choice(len(states), p=hh.transmat[path[-1]])))
    obs = []
    for i in path:
        shown = looks_like.get(states[i][0], states[i][0])
        votes = {(a, "bowl"): (0.8 if a == shown else 0.05)
                 for a in ("fill", "pour", "stir", "eat")}
        obs.append(hh.soft(votes))
    return obs, path


def test_adapted_posteriors_without_weight_are_the_filter_and_the_fixed_lag():
    hh = _routine_hmm()
    obs, _ = _draw_routine(hh, {}, 30, np.random.default_rng(0))
    post = adapted_posteriors(hh, obs, component=0, weight=0.0, lags=(0, 1, 3))
    assert np.allclose(post[0], hh.filter(obs))
    assert np.allclose(post[1], hh.fixed_lag(obs, 1))
    assert np.allclose(post[3], hh.fixed_lag(obs, 3))
    # decided observations (indices) are one-hot soft evidence
    idx = [int(np.argmax(o)) for o in obs]
    assert np.allclose(adapted_posteriors(hh, idx, weight=0.0, lags=(0,))[0], hh.filter(idx))


def test_adapted_posteriors_recount_the_action_factor_from_the_steps_before():
    """Step by step by hand, with the HMM's own filter and fixed-lag smoother: B_h at step t is
    the held-out action counts plus weight × Σ_{s<t} P(state_s | o_1..o_t−1) q_s(action), the
    object factor as counted; online is the filter under it, one step late the smoother of
    o_1..o_t+1 under the next step's B_h."""
    import copy

    hh = _routine_hmm()
    obs, _ = _draw_routine(hh, {"stir": "pour", "pour": "stir"}, 12, np.random.default_rng(3))
    w = 2.5
    actions = list(dict.fromkeys(o[0] for o in hh.observations))
    share = np.array([[sum(q[k] for k, o in enumerate(hh.observations) if o[0] == a)
                       for a in actions] / q.sum() for q in obs])
    ref, Bs = copy.copy(hh), []
    for t in range(len(obs)):
        expected = np.zeros_like(hh.factor_counts[0])
        if t:
            ref.emissionprob = Bs[-1]
            gamma = ref.fixed_lag(obs[:t], t)
            expected = gamma.T @ share[:t]
        Bs.append(hh.factored([hh.factor_counts[0] + w * expected, hh.factor_counts[1]]))
    online, late = [], []
    for t in range(len(obs)):
        ref.emissionprob = Bs[t]
        online.append(ref.filter(obs[:t + 1])[-1])
        ref.emissionprob = Bs[min(t + 1, len(obs) - 1)]
        late.append(ref.fixed_lag(obs[:t + 2], 1)[t])
    post = adapted_posteriors(hh, obs, component=0, weight=w, lags=(0, 1))
    assert np.allclose(post[0], online) and np.allclose(post[1], late)
    assert not np.allclose(post[0], hh.filter(obs))   # it did adapt


def test_adapted_posteriors_are_causal_and_learn_a_new_subjects_look():
    """A subject whose pour and stir look to the low level like the held-out subject's stir and
    pour: with B_h fixed from the held-out subject, the branch after fill is decided wrong; adapted
    online, the routine (a pour is always followed by a stir, a stir by eat) teaches B_h how
    this subject's two look, and the branch is decided right. The adaptation uses no step after
    t + lag."""
    hh = _routine_hmm()
    rng = np.random.default_rng(1)
    obs, path = _draw_routine(hh, {"stir": "pour", "pour": "stir"}, 400, rng)
    fixed = hh.filter(obs).argmax(1)
    post = adapted_posteriors(hh, obs, component=0, weight=1.0, lags=(0, 1))
    truth = np.asarray(path)
    late = slice(200, None)                           # once the subject has been seen a while
    acc_fixed = np.mean(fixed[late] == truth[late])
    acc_adapted = np.mean(post[0].argmax(1)[late] == truth[late])
    assert acc_adapted > acc_fixed + 0.1, (acc_fixed, acc_adapted)
    assert hh.factor_counts[0][2].argmax() == 2       # the held-out counts are left as they were
    # causal: changing step 250 changes nothing before it online, and nothing before 249 at
    # lag 1
    other = list(obs)
    other[250] = hh.soft({("eat", "bowl"): 1.0})
    post2 = adapted_posteriors(hh, other, component=0, weight=1.0, lags=(0, 1))
    assert np.allclose(post2[0][:250], post[0][:250])
    assert np.allclose(post2[1][:249], post[1][:249])
    assert not np.allclose(post2[0][250], post[0][250])


def test_adapted_posteriors_refuse_what_they_cannot_adapt():
    plain = SequenceHMM(["a", "b"], ["x", "y"]).fit_emissions([("a", "x"), ("b", "y")])
    with pytest.raises(ValueError, match="factored emissions"):
        adapted_posteriors(plain, [0, 1])
    refit = _routine_hmm()
    refit.fit_emissions([(refit.states[0], refit.observations[0])])   # no longer factored
    with pytest.raises(ValueError, match="factored emissions"):
        adapted_posteriors(refit, [0])
    hh = _routine_hmm()
    with pytest.raises(ValueError, match="component 2"):
        adapted_posteriors(hh, [0], component=2)
    for bad in (-1.0, float("nan")):
        with pytest.raises(ValueError, match="weight must be"):
            adapted_posteriors(hh, [0], weight=bad)
    with pytest.raises(ValueError, match="soft evidence"):
        adapted_posteriors(hh, [np.zeros(3)])


def test_fixed_lag_and_smoothing_are_the_posteriors_given_the_steps_after():
    """fixed_lag(lag) is P(x_t | o_1..o_t+lag): lag 0 the filter, a whole sequence's lag the
    forward–backward posteriors (hmmlearn's, for decided observations), and lags between a
    brute sum over every state path (here with soft evidence too)."""
    import itertools

    rng = np.random.default_rng(5)
    n, k, T = 3, 4, 6
    hh = SequenceHMM(range(n), range(k))
    hh.startprob = rng.dirichlet(np.ones(n))
    hh.transmat = rng.dirichlet(np.ones(n), size=n)
    hh.emissionprob = rng.dirichlet(np.ones(k), size=n)
    obs = [int(o) for o in rng.integers(0, k, T)]
    assert np.allclose(hh.fixed_lag(obs, 0), hh.filter(obs))
    ref = hmm.CategoricalHMM(n_components=n, n_features=k)
    ref.startprob_, ref.transmat_, ref.emissionprob_ = (hh.startprob, hh.transmat,
                                                        hh.emissionprob)
    whole = ref.predict_proba(np.array(obs)[:, None])   # forward–backward
    assert np.allclose(hh.fixed_lag(obs, T), whole)
    assert np.allclose(hh.fixed_lag(obs, T - 1), whole)   # the first step sees the last

    soft = [rng.dirichlet(np.ones(k)) for _ in range(T)]
    mixed = [soft[0], obs[1], soft[2], obs[3], soft[4], obs[5]]

    def brute(seq, upto):   # P(x_t | o_1..o_upto) by summing over every path
        p = np.zeros((upto + 1, n))
        for path in itertools.product(range(n), repeat=upto + 1):
            w = hh.startprob[path[0]] * hh.evidence(seq[0])[path[0]]
            for s in range(1, upto + 1):
                w *= hh.transmat[path[s - 1], path[s]] * hh.evidence(seq[s])[path[s]]
            p[np.arange(upto + 1), path] += w
        return p / p.sum(1, keepdims=True)

    for lag in (1, 2):
        got = hh.fixed_lag(mixed, lag)
        for t in range(T):
            assert np.allclose(got[t], brute(mixed, min(t + lag, T - 1))[t])
    assert hh.fixed_lag([], 1).shape == (0, n)
    with pytest.raises(ValueError, match="lag must be"):
        hh.fixed_lag(obs, -1)
    with pytest.raises(ValueError, match="lag must be"):
        hh.fixed_lag(obs, 1.5)


def test_factored_emissions_multiply_each_components_confusion():
    """PAD's B_h over (action, part, tool) triples: each component counted given the true
    state, smoothed over that component's values, and multiplied."""
    from pad.core.sequence import product_alphabet

    states = [("saw", "board"), ("hammer", "bolt")]
    obs = product_alphabet(("saw", "hammer"), ("board", "bolt", ""))
    assert len(obs) == 6 and obs[0] == ("saw", "board") and obs[-1] == ("hammer", "")
    hh = SequenceHMM(states, obs)
    # the sawing's part is mostly mistaken for the bolt; the action never is
    pairs = [(states[0], ("saw", "bolt"))] * 3 + [(states[0], ("saw", "board"))] + [
        (states[1], ("hammer", "bolt"))] * 4
    hh.fit_factored_emissions(pairs, alpha=0.5)
    B = hh.emissionprob
    assert np.allclose(B.sum(1), 1.0)
    p_action = (4 + 0.5) / (4 + 1.0)
    p_part = (3 + 0.5) / (4 + 1.5)
    assert np.isclose(B[0, obs.index(("saw", "bolt"))], p_action * p_part)
    # the part's confusion does not make a sawing look like a hammering: the action decides
    assert B[0, obs.index(("saw", "bolt"))] > 5 * B[1, obs.index(("saw", "bolt"))]
    with pytest.raises(ValueError, match="component 1 value 'nut'"):
        hh.fit_factored_emissions([(states[0], ("saw", "nut"))])
    with pytest.raises(ValueError, match="not the product"):
        SequenceHMM(states, obs[:-1]).fit_factored_emissions(pairs)
    with pytest.raises(ValueError, match="not the product"):    # as long, but not the product
        SequenceHMM(states, obs[:-1] + [obs[0]]).fit_factored_emissions(pairs)
    with pytest.raises(ValueError, match="true state \\('drill'"):
        hh.fit_factored_emissions([(("drill", "board"), ("saw", "board"))])
    with pytest.raises(ValueError, match="tuple observations"):
        SequenceHMM(states, [0, 1]).fit_factored_emissions(pairs)


def test_soft_evidence_is_the_expected_likelihood_of_one_windows_decision():
    """A split vote (55 % pour, 45 % stir) leaves the decision to the sequential constraint,
    where the majority as a hard decision overrules it; one-hot weights are the hard decision;
    B_h counted from window shares is the expected count."""
    states = ["pour(milk)", "stir(cup)", "pour(cup)"]
    hh = SequenceHMM(states, ["pour", "stir"], alpha=0.01)
    # after pouring the milk: a stir 7 times in 10, a pour into the cup 3 times
    hh.fit_transitions([["pour(milk)", "stir(cup)"]] * 7 + [["pour(milk)", "pour(cup)"]] * 3)
    # the trainer's mid level is right 99 times in 100
    hh.fit_emissions([("pour(milk)", "pour")] * 99 + [("pour(milk)", "stir")]
                     + [("stir(cup)", "stir")] * 99 + [("stir(cup)", "pour")]
                     + [("pour(cup)", "pour")] * 99 + [("pour(cup)", "stir")], alpha=0.01)
    B = hh.emissionprob
    first = hh.observation_index("pour")
    split = hh.soft({"pour": 0.55, "stir": 0.45})
    assert np.allclose(hh.evidence(split), 0.55 * B[:, 0] + 0.45 * B[:, 1])
    assert np.allclose(hh.evidence(hh.soft({"pour": 3.0})), B[:, 0])   # normalised, one-hot
    hard = hh.filter([first, hh.observation_index("pour")])
    soft = hh.filter([first, split])
    assert states[int(hard[1].argmax())] == "pour(cup)"     # the majority overrules the habit
    assert states[int(soft[1].argmax())] == "stir(cup)"     # the split vote does not
    assert hh.viterbi([first, split]) == [0, 1]
    assert np.allclose(hh.filter([hh.soft({"pour": 1.0})]), hh.filter([first]))
    # window shares as fractional counts: ten executions voting 90 % stir give the B_h of
    # nine decided stirs and one decided pour
    soft_fit = SequenceHMM(states, ["pour", "stir"]).fit_emissions(
        [("stir(cup)", "stir", 0.9), ("stir(cup)", "pour", 0.1)] * 10, alpha=0.01)
    count_fit = SequenceHMM(states, ["pour", "stir"]).fit_emissions(
        [("stir(cup)", "stir")] * 9 + [("stir(cup)", "pour")], alpha=0.01)
    assert np.allclose(soft_fit.emissionprob, count_fit.emissionprob)
    with pytest.raises(ValueError, match="shape"):
        hh.evidence(np.ones(3))
    with pytest.raises(ValueError, match="non-negative"):
        hh.evidence(np.array([1.0, -0.5]))
    with pytest.raises(ValueError, match="not in the alphabet"):
        hh.soft({"shake": 1.0})
    with pytest.raises(ValueError, match="weight"):
        hh.fit_emissions([("stir(cup)", "stir", -1.0)])


def test_feature_assembler_matches_feature_stream():
    rng = np.random.default_rng(0)
    T = 30
    joints = rng.normal(size=(T, 20, 3))
    a = rng.normal(size=(T, 8))
    g = rng.normal(size=(T * 5, 3, 3))
    f = rng.random((T * 5, 4))
    v = rng.random((T * 5, 4)) > 0.2
    X = feature_stream(joints, a, g, f, v, side=-1)
    fa = FeatureAssembler(side=-1)
    rows = []
    for k in range(T):
        for i in range(max((k - 1) * 5 + 1, 0), k * 5 + 1):
            fa.add_glove(g[i])
            fa.add_force(f[i], v[i])
        rows.append(fa.frame(joints[k], a[k]))
    assert X.shape == (T, len(FEATURES))
    assert np.allclose(np.array(rows), X)
    assert feature_indices(("arm", "force")) == GROUPS["arm"] + GROUPS["force"]
    with pytest.raises(ValueError, match="unknown feature 'elbow'"):
        feature_indices(("elbow",))


def test_wrist_angles_enter_as_motion():
    """A wrist held bent (its posture: where the part lies, the subject's size) gives no feature,
    as the hand's position does not; its motion does. The fingers stay angles."""
    from pad.core.features import WRIST

    T = 200
    t = np.arange(T * 5) / 100.0
    g = np.zeros((T * 5, 3, 3))
    g[:, 0, 1] = 0.6                                   # index pitch: a grip, kept as it is
    g[:, 2, :] = [0.3, -0.2, -0.44]                    # the wrist held bent ...
    g[:, 2, 0] += 0.2 * np.sin(2 * np.pi * 2.0 * t)    # ... and turning 2 Hz in roll
    X = feature_stream(np.zeros((T, 20, 3)), np.zeros((T, 8)), g, np.zeros((T * 5, 4)),
                       np.ones((T * 5, 4), bool), side=-1)
    w = X[:, WRIST]
    assert np.abs(w[:, 1:]).max() < 1e-9                 # pitch and yaw: posture only
    assert abs(w[100:, 0].mean()) < 0.01                 # roll: the offset is gone ...
    assert 0.15 < np.abs(w[100:, 0]).max() < 0.25        # ... the turning is kept
    assert np.allclose(X[:, FEATURES.index("index_pitch")], 0.6)


def test_manipulated_object_under_the_hand_and_held_while_away():
    T = 40
    objects = np.tile(np.array([[0.3, 0.0, 0.9], [0.3, 0.15, 0.9]]), (T, 1, 1))
    hand = np.zeros((T, 3))
    hand[:20] = [0.3, 0.14, 1.0]     # at object 1 ...
    hand[20:] = [0.0, 0.0, 1.4]      # ... then up at the mouth, nearer object 0 in the plane
    k = manipulated_objects(hand, objects)
    assert (k[10:] == 1).all()
    tools = objects.copy()
    tools[25:, 0] = hand[25:] + [0.05, 0, 0]   # object 0 picked up and held from frame 25
    k = manipulated_objects(hand, tools, reach=0.15, moved=0.05)
    assert (k[:25] == -1).all() and (k[25:] == 0).all()
    with pytest.raises(ValueError, match="objects must be"):
        manipulated_objects(hand, objects[:, :, :2])


def test_delta_features_are_each_features_rate_of_change():
    """``skeleton_real.with_deltas``: (T, F) → (T, 2F), the second half the central-difference
    rate [unit/s]; a push and a pull (the same postures in opposite orders) differ in it."""
    from pad.evals.skeleton_real import RATE_HZ, _cols, with_deltas
    t = np.arange(30) / RATE_HZ
    push = np.c_[np.linspace(0, 1, 30), np.sin(t)]
    D = with_deltas(push)
    assert D.shape == (30, 4) and np.array_equal(_cols(D, False), push)
    assert np.allclose(D[1:-1, 2], RATE_HZ / 29) and np.allclose(D[5:-5, 3], np.cos(t[5:-5]),
                                                                    atol=0.01)
    pull = push[::-1]
    assert np.allclose(with_deltas(pull)[:, 2], -RATE_HZ / 29)
    assert with_deltas(push[:1]).shape == (1, 4)


def test_normalise_refuses_nan_and_negative_probabilities():
    """A NaN likelihood used to come out as a uniform guess; it is a bug upstream and says so."""
    assert np.allclose(bayes.normalise(np.array([2.0, 1.0, 1.0])), [0.5, 0.25, 0.25])
    assert np.allclose(bayes.normalise(np.zeros(4)), 0.25)          # all zero: uniform, as before
    for bad in ([np.nan, 0.2, 0.1], [0.5, -0.1, 0.6], [np.inf, 1.0, 0.0]):
        with pytest.raises(ValueError, match="finite and ≥ 0"):
            bayes.normalise(np.array(bad))
