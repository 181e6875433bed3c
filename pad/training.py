"""``pad train``: the recognizer's models from simulated training sessions of subject 1.

The action HMMs (feature-level fusion: the union of each action's selected features, Eq. 4.3),
the threshold model from the stretches between actions, P(A | P, T) counted from the session, and
the object recognizer's measured confusion, and the high-level HMM of 3.3.4 over (action, part,
tool) triples — A_h counted from assembly routines (:func:`pad.sims.scenario.assembly_routine`;
orders only), B_h from the online recognizer's steps on held-out routines of subject 1 —
bundled as a :class:`pad.core.recognizer.RecognizerModel` folder (``model.json`` +
``action_hmms.npz`` + ``priors.npz`` + ``high_level.npz``).
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

from pad.core.anthropometry import subject_set
from pad.core.hmm import ActionHMMs
from pad.core.recognizer import RecognizerModel
from pad.core.sequence import SequenceHMM, check_observation_kind
from pad.sims import actions as A
from pad.sims import catalog


#: the training protocol's revision, kept in the model's meta: ``pad demo`` retrains a default
#: model made under an older one (2: inserting is trained with the bolt and with the screw;
#: 3: the simulator keeps a tool in the hand and a long part within reach; 4: the high-level HMM;
#: 5: its B_h counted from the held-out steps' window votes, the soft evidence it is then given;
#: 6: the wrist angles as motion, features version 2; 7: no two objects on the table overlap, the
#: elongated ones lie along the table's depth; 8: every object's centre on the table, the PAD
#: actions' objects across the centre line where the acting side is full; 9: the torso bends over
#: the table for what lies beyond the standing arm; 10: P(decided | true) from the object
#: confusion re-measured at the current recognizer, stale since session 20 by one wrench scene;
#: 11: that confusion re-measured after the recognizer's claims and height gate changed, session
#: 35: the nut and the wrench no longer missed in that run's scenes; 12: re-measured after the
#: start scores' thin-part tolerance and the planar ICP's seen-side half, session 36: the drill
#: and the G clamp no longer missed)
PROTOCOL = 12
#: assembly routines the high level's transitions are counted from (orders only), and those
#: the training subject performs for its emissions
ROUTINES = 500
HELD_ROUTINES = 8


def is_current(meta: dict) -> bool:
    """Whether a model's ``meta`` says it was trained under this :data:`PROTOCOL`."""
    return meta.get("protocol") == PROTOCOL


def train_pad_model(out: str | Path, object_confusion: str, repeats: int = 6, seed: int = 0,
                    progress: Callable[[str], None] = lambda s: None,
                    evidence: str = "soft", votes_from: str = "mid") -> RecognizerModel:
    from pad.core import bayes
    from pad.evals import actions as EA
    from pad.evals.cli import load_object_context
    from pad.evals.recordings import record_many
    from pad.sims.scenario import session_seed

    ctx, ctx_file = load_object_context(object_confusion)
    subject = subject_set("fine:1")[0]
    progress(f"simulating {repeats} training sessions of the 9 PAD actions (subject 1), and a "
             "held-out session to calibrate P(ψ_a | λ_j)")
    rec, held = record_many([("pad-actions", subject, repeats, session_seed(seed, "train")),
                             ("pad-actions", subject, max(2, repeats // 2),
                              session_seed(seed, "held"))])   # side by side: one per core
    per_action, union, _ = EA.select(rec, A.PAD_ACTIONS)
    bank = ActionHMMs(features=union, seed=seed).fit(
        EA.training_segments(rec, A.PAD_ACTIONS), EA.background_segments(rec),
        progress=progress)
    bank.calibrate_temperature(EA.training_segments(held, A.PAD_ACTIONS))
    parts = tuple(o for o, c in catalog.CATALOG.items() if c.kind == "part")
    tools = tuple(o for o, c in catalog.CATALOG.items() if c.kind == "tool") + (None,)
    ptm = bayes.PartToolActionModel(A.PAD_ACTIONS, parts, tools).fit(
        (s.action, s.target, s.tool) for s in rec.segments)
    model = RecognizerModel(bank, tuple(A.PAD_ACTIONS), parts, tools, ptm.table,
                            tuple(ctx.classes), ctx.p_decided, side=rec.side,
                            meta={"trained_on": "pad-actions, subject 1", "protocol": PROTOCOL,
                          "repeats": repeats,
                                  "seed": seed, "object_confusion": ctx_file,
                                  "selected_features": per_action})
    progress(f"the high-level HMM: transitions from {ROUTINES} assembly routines, emissions "
             f"from the steps recognized in {HELD_ROUTINES} held-out ones")
    model.high_level = train_high_level(model, seed, progress=progress, evidence=evidence,
                                        votes_from=votes_from)
    model.save(out)
    return model


def train_high_level(model: RecognizerModel, seed: int, routines: int = ROUTINES,
                     held_routines: int = HELD_ROUTINES, reference: str = "red board",
                     progress: Callable[[str], None] = lambda s: None,
                     evidence: str = "soft", votes_from: str = "mid") -> SequenceHMM:
    """λ_h of 3.3.4 for PAD's steps: states the (action, part, tool) triples of assembly steps,
    π_h and A_h counted from ``routines`` assembly routines drawn from ``seed`` (their orders
    only), B_h the factored confusion of the online recognizer's mid-level triples on
    ``held_routines`` assembly routines performed by the training subject (rendered, seeds of
    the held-out role; each true step against the recognized step overlapping it most): with
    ``evidence="soft"`` each held-out step counts the share of its windows deciding each
    action (with its part and tool; :meth:`pad.core.sequence.SequenceHMM.evidence`), with
    ``"hard"`` its decided triple. The reference part is never a step's part, so a step on it
    is observed with the part ''. ``votes_from``: whose window decisions those are — ``mid``,
    the Bayesian model's, or ``low``, the action HMMs' (:meth:`RecognizerModel.observed`).
    Sets ``model.high_level_reference``, ``model.high_level_evidence`` and
    ``model.high_level_votes_from`` and records the held-out steps per state in
    ``model.meta``."""
    check_observation_kind(evidence, votes_from)
    import numpy as np

    from pad.evals.online import answering, recognize, true_triple
    from pad.evals.recordings import record_many
    from pad.sims.scenario import assembly_routine, session_seed

    rng = np.random.default_rng([session_seed(seed, "train"), 7])
    seqs = [[true_triple(s, reference) for s in assembly_routine(rng)] for _ in range(routines)]
    states = sorted({st for q in seqs for st in q})
    hmm = SequenceHMM(states, model.observation_alphabet()).fit_transitions(seqs)
    jobs = [("assembly", subject_set("fine:1")[0], 1, routine_seed(seed, "held", 0, r))
            for r in range(held_routines)]
    recs = record_many(jobs, progress=lambda d, n: progress(f"rendered {d}/{n} held-out "
                                                              "assembly routines"))
    model.high_level_reference = reference    # vote_weights names a step on it with part ''
    model.high_level_votes_from = votes_from  # observed() picks the level's votes
    pairs, held = [], []
    for (*_, s), rec in zip(jobs, recs):
        steps = [st for _, st in recognize(model, rec, s, reference, high_level=False)]
        for seg, st in zip(rec.segments, answering(rec, steps)):
            true = true_triple(seg, reference)
            if st is None or true not in states:
                continue
            held.append(true)
            decided, shares = model.observed(st.mid_level, st.votes, st.low_votes)
            if evidence == "soft":
                pairs += [(true, o, w) for o, w in model.vote_weights(decided, shares).items()]
            else:
                pairs.append((true, decided))
    counts = {"/".join(st): held.count(st) for st in states}
    model.meta["high_level_held_steps"] = counts
    missing = [k for k, v in counts.items() if v == 0]
    if missing:
        progress(f"warning: no held-out step of {', '.join(missing)}: its emissions are "
                 "uniform")
    model.high_level_evidence = evidence
    return hmm.fit_factored_emissions(pairs)


def routine_seed(seed: int, role: str, subject: int, routine: int) -> int:
    """The seed of assembly routine ``routine`` of a run with ``seed``: the training subject's
    held-out ones (``"held"``, ``subject`` 0) or test subject ``subject``'s (``"test"``, by its
    place in the test set, as :func:`pad.sims.scenario.session_seed`); distinct for every
    seed ≥ 0, role, subject < 990 and routine < 1000."""
    if not 0 <= routine < 1000:
        raise ValueError(f"routine must be in 0..999, got {routine}")
    if not 0 <= subject < 990 or seed < 0:
        raise ValueError(f"routine seeds need seed ≥ 0 and fewer than 990 test subjects, got "
                         f"seed {seed}, subject {subject}")
    from pad.sims.scenario import session_seed

    return session_seed(seed, role, subject) * 1000 + routine
