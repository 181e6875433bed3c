"""``pad train``: the recognizer's models from simulated training sessions of subject 1.

The action HMMs (feature-level fusion: the union of each action's selected features, Eq. 4.3),
the threshold model from the stretches between actions, P(A | P, T) counted from the session, and
the object recognizer's measured confusion, bundled as a :class:`pad.core.recognizer.
RecognizerModel` folder (``model.json`` + ``action_hmms.npz`` + ``priors.npz``).
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

from pad.core.anthropometry import subject_set
from pad.core.hmm import ActionHMMs
from pad.core.recognizer import RecognizerModel
from pad.sims import actions as A
from pad.sims import catalog


#: the training protocol's revision, kept in the model's meta: ``pad demo`` retrains a default
#: model made under an older one (2: inserting is trained with the bolt and with the screw;
#: 3: the simulator keeps a tool in the hand and a long part within reach)
PROTOCOL = 3


def is_current(meta: dict) -> bool:
    """Whether a model's ``meta`` says it was trained under this :data:`PROTOCOL`."""
    return meta.get("protocol") == PROTOCOL


def train_pad_model(out: str | Path, object_confusion: str, repeats: int = 6, seed: int = 0,
                    progress: Callable[[str], None] = lambda s: None) -> RecognizerModel:
    from pad.core import bayes
    from pad.evals import actions as EA
    from pad.evals.cli import load_object_context
    from pad.evals.recordings import record
    from pad.sims.scenario import session_seed

    ctx, ctx_file = load_object_context(object_confusion)
    progress(f"simulating {repeats} training sessions of the 9 PAD actions (subject 1)")
    rec = record("pad-actions", subject_set("fine:1")[0], repeats, session_seed(seed, "train"))
    per_action, union, _ = EA.select(rec, A.PAD_ACTIONS)
    bank = ActionHMMs(features=union, seed=seed).fit(
        EA.training_segments(rec, A.PAD_ACTIONS), EA.background_segments(rec),
        progress=progress)
    progress("simulating a held-out session to calibrate P(ψ_a | λ_j)")
    held = record("pad-actions", subject_set("fine:1")[0], max(2, repeats // 2),
                  session_seed(seed, "held"))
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
    model.save(out)
    return model
