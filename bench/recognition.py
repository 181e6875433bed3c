"""``pad bench recognition``: per-frame cost of the online recognition stack against hmmlearn.

The stack, per 20 Hz skeleton frame: close a feature frame (FeatureAssembler), score the window
ending there under the 9 PAD action HMMs and the threshold model (OnlineScorer: one quantisation,
one vectorised scaled forward pass), turn the scores into P(ψ_a | λ_j), apply the part + tool
Bayesian model (Eq. 4.6-4.9) and one step of the high-level filter. The baseline, in the same run,
is what one would write with hmmlearn directly: quantise the frame and call
``CategoricalHMM.score()`` on the 15-frame window for each of the 10 models. Models are trained on
a simulated pad-actions session of subject 1; both sides score the same frames and must agree.
Each figure is the median of ``--rounds`` alternating rounds (a drift or a busy moment of the
machine hits both sides alike), with each round's ratio in the JSON.
"""
from __future__ import annotations

import time

import numpy as np

from pad.provenance import environment


def main(args) -> int:
    from hmmlearn import hmm
    from rich.table import Table

    from pad.cli import _console, _print_json_last
    from pad.core import bayes
    from pad.core.anthropometry import subject_set
    from pad.core.features import FeatureAssembler
    from pad.core.hmm import ActionHMMs
    from pad.core.sequence import SequenceHMM
    from pad.evals import actions as EA
    from pad.evals.recordings import record
    from pad.sims import actions as A
    from pad.sims import catalog

    rec = record("pad-actions", subject_set("fine:1")[0], args.repeats, args.seed)
    _, union, _ = EA.select(rec, A.PAD_ACTIONS)
    bank = ActionHMMs(features=union, seed=args.seed).fit(
        EA.training_segments(rec, A.PAD_ACTIONS), EA.background_segments(rec))
    parts = [o for o, c in catalog.CATALOG.items() if c.kind == "part"]
    tools = [o for o, c in catalog.CATALOG.items() if c.kind == "tool"] + [None]
    ptm = bayes.PartToolActionModel(A.PAD_ACTIONS, tuple(parts), tuple(tools)).fit(
        (s.action, s.target, s.tool) for s in rec.segments)
    states = [(s.action, s.target) for s in rec.segments]
    states = list(dict.fromkeys(states))
    hh = SequenceHMM(states, list(range(len(states)))).fit_transitions([states])
    cols = [bank.actions.index(a) for a in A.PAD_ACTIONS]
    p_part = np.full(len(parts), 1.0 / len(parts))
    p_tool = np.full(len(tools), 1.0 / len(tools))
    X = rec.X[: args.frames]
    joints, angles = np.zeros((20, 3)), np.zeros(8)

    # --- PAD's online stack ---------------------------------------------------------------------
    def pad_stack() -> tuple[float, list]:
        fa, on = FeatureAssembler(side=-1), bank.online()
        hp, scores = None, []
        t0 = time.perf_counter()
        for x in X:
            fa.add_glove(np.zeros((3, 3)))
            fa.add_force(np.zeros(4), np.ones(4, bool))
            fa.frame(joints, angles)        # the assembler's own cost (its output is unused)
            s = on.push(x)
            if s is None:
                continue
            L = bank.likelihoods(s)[cols]
            post = ptm.posterior(L, p_part, p_tool)
            hp = hh.step(hp, int(post.argmax()) % len(states))
            scores.append(s)
        return (time.perf_counter() - t0) / len(X), scores

    # --- baseline: hmmlearn score() per window per model -----------------------------------------
    models = []
    for m in bank.models:
        h = hmm.CategoricalHMM(m.transmat.shape[0], n_features=bank.n_symbols)
        h.startprob_, h.transmat_, h.emissionprob_ = m.window_start, m.transmat, m.emissionprob
        models.append((m, h))
    W = bank.window
    n_base = min(len(X), args.baseline_frames)

    def hmmlearn_per_window() -> tuple[float, list]:
        scores, sym_hist = [], []
        m0 = models[0][0]                   # every model shares the first one's quantiser
        t0 = time.perf_counter()
        for x in X[:n_base]:
            z = (x[list(m0.features)] - m0.mu) / m0.sd
            sym_hist.append(int(((m0.codebook - z) ** 2).sum(1).argmin()))
            if len(sym_hist) < W:
                continue
            win = np.array(sym_hist[-W:]).reshape(-1, 1)
            scores.append([h.score(win) for _, h in models])
        return (time.perf_counter() - t0) / n_base, scores

    rounds_ours, rounds_base = [], []
    for _ in range(args.rounds):            # alternating, so a drift hits both alike
        t, ours = pad_stack()
        rounds_ours.append(t)
        t, base = hmmlearn_per_window()
        rounds_base.append(t)
    agree = float(np.max(np.abs(np.array(base) - np.array(ours[:len(base)]))))
    t_ours, t_base = float(np.median(rounds_ours)), float(np.median(rounds_base))
    res = {"frames": len(X), "baseline_frames": n_base, "models": len(bank.models),
           "window": W, "stack_ms_per_frame": round(t_ours * 1000, 4),
           "hmmlearn_ms_per_frame": round(t_base * 1000, 4),
           "speedup_vs_hmmlearn": round(t_base / t_ours, 1), "rounds": args.rounds,
           "speedup_per_round": [round(b / o, 1) for o, b in zip(rounds_ours, rounds_base)],
           "max_abs_loglik_difference": agree}
    t = Table(title="online recognition, per 20 Hz frame (same frames, same models; median of "
                    f"{args.rounds} alternating rounds)")
    for c in ("", "ms / frame", "frames"):
        t.add_column(c)
    t.add_row("PAD stack: features + 10 HMMs + Bayes + high-level", f"{t_ours * 1000:.3f}",
              str(len(X)))
    t.add_row("hmmlearn score() per window per model", f"{t_base * 1000:.3f}", str(n_base))
    t.add_row("speed-up", f"{t_base / t_ours:.1f}×", "")
    _console().print(t)
    print(f"largest log-likelihood difference between the two: {agree:.2e}")
    if args.json:
        _print_json_last({**res, "environment": environment()})
    return 0
