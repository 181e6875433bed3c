"""What the recognizers publish, level by level (Fig. 3.2 / 4.5), on ``pad/recog/...`` keys."""
from __future__ import annotations

from typing import Annotated

import numpy as np

from ._model import F, message


@message("pad.ObjectDetections", 1)
class ObjectDetections:
    """The objects on the table after one scene cloud (3.3.1, 4.3.1, 5.4.1): those recognized in
    it, and tracks it did not contradict (kept at their last pose)."""

    labels: Annotated[list[str], F(doc="instance labels, stable across scans (track ids)")]
    classes: Annotated[list[str], F(doc="recognized class of each instance (sims.catalog names)")]
    T_world_object: Annotated[np.ndarray, F(unit="m", frame="world", dtype="float64",
                                            shape=(None, 4, 4), finite=True,
                                            doc="pose of each object's base frame")]
    fitness: Annotated[np.ndarray, F(unit="1", dtype="float64", shape=(None,), ge=0.0, le=1.0,
                                     doc="share of the template's points matched")]
    rmse: Annotated[np.ndarray, F(unit="m", dtype="float64", shape=(None,), ge=0.0,
                                  doc="inlier RMS distance of the template to the scene")]
    vocabulary: Annotated[list[str], F(doc="the classes P(O | ψ_o) is over")]
    posterior: Annotated[np.ndarray, F(unit="1", dtype="float64", shape=(None, None), ge=0.0, le=1.0,
                                       doc="P(O | ψ_o) of each detection over the vocabulary, "
                                           "from the recognizer's measured confusion")]
    fresh: Annotated[bool, F(doc="False when this cloud was not recognized anew (the recognizer "
                                 "was still busy with an earlier one): the tracks as they "
                                 "stand, sent so that consumers' sensor time advances")] = True


@message("pad.ActionLikelihoods", 1)
class ActionLikelihoods:
    """Low level (3.3.2): every action HMM's score of the window ending at this frame."""

    actions: Annotated[list[str], F(doc="action names, the order of the arrays")]
    loglik: Annotated[np.ndarray, F(unit="nat", dtype="float64", shape=(None,), finite=True,
                                    doc="log P(ψ_a | λ_j) of the 15-frame window")]
    threshold_loglik: Annotated[float, F(unit="nat", doc="the threshold model's log-likelihood")]
    likelihood: Annotated[np.ndarray, F(unit="1", dtype="float64", shape=(None,), ge=0.0, le=1.0,
                                        doc="P(ψ_a | λ_j) normalised over the actions")]
    detected: Annotated[bool, F(doc="an action is under way (some model beats its threshold "
                                    "and the threshold model)")]


@message("pad.ActionPosterior", 1)
class ActionPosterior:
    """Mid level (Eq. 3.3 / 4.6): the Bayesian posterior with the object context."""

    actions: Annotated[list[str], F(doc="action names, the order of posterior")]
    posterior: Annotated[np.ndarray, F(unit="1", dtype="float64", shape=(None,), ge=0.0, le=1.0,
                                       doc="P(A | ψ_a, ψ_p, ψ_t)")]
    part: Annotated[str, F(doc="the manipulated part ('' if none seen)")]
    tool: Annotated[str, F(doc="the tool in use ('' = N/A)")]
    decision: Annotated[str, F(doc="argmax action while detected, '' otherwise")]


@message("pad.RecognizedStep", 1)
class RecognizedStep:
    """A finished step (5.4.2: all HMMs low again): action, part, tool, when, how sure. The
    decision is the last configured level's: the high-level HMM's (3.3.4) when the model has one,
    else the Bayesian model's; the levels below are kept beside it."""

    index: Annotated[int, F(doc="0, 1, 2, … in the order the steps ended", ge=0)]
    action: Annotated[str, F(doc="the decided action")]
    part: Annotated[str, F(doc="the manipulated part (P1 of Eq. 5.7); '' if none was seen")]
    tool: Annotated[str, F(doc="the tool used; '' = N/A")]
    t_start: Annotated[int, F(unit="ns", doc="first frame of the step, sensor clock", ge=0)]
    t_end: Annotated[int, F(unit="ns", doc="last frame of the step, sensor clock", ge=0)]
    windows: Annotated[int, F(doc="sliding windows the decision is over", ge=0)]
    low_level: Annotated[str, F(doc="what the HMMs alone decided")]
    confidence: Annotated[float, F(unit="1", doc="share of the windows that voted for the "
                                            "Bayesian model's action (mid_action)",
                                   ge=0.0, le=1.0)]
    actions: Annotated[list[str], F(doc="order of posterior")]
    posterior: Annotated[np.ndarray, F(unit="1", dtype="float64", shape=(None,), ge=0.0, le=1.0,
                                       doc="mean Bayesian posterior over the step")]
    mid_action: Annotated[str, F(doc="the Bayesian model's action (Eq. 4.6-4.9), before the "
                                     "high level; '' from a sender without the field")] = ""
    mid_part: Annotated[str, F(doc="the part the Bayesian model's step was on")] = ""
    mid_tool: Annotated[str, F(doc="the tool of the Bayesian model's step; '' = N/A")] = ""
    high_level_p: Annotated[float, F(unit="1", ge=-1.0, le=1.0,
                                     doc="P(action, part, tool | the steps so far), the high-"
                                         "level HMM's forward filter (Fig. 3.9); -1 = no "
                                         "high-level stage")] = -1.0


@message("pad.ModelCloud", 1)
class ModelCloud:
    """A 3D model made on the Lazy Susan (5.3.1): a part before the task, or the assembled part
    after a step — views merged by the turntable's known angles, in the model's own frame."""

    kind: Annotated[str, F(doc="'part': one part before the task; 'assembly': after a step",
                           choices=("part", "assembly"))]
    name: Annotated[str, F(doc="the part's name (part) or the reference part's (assembly)")]
    step: Annotated[int, F(doc="the step it was scanned after; -1 for a part model", ge=-1)]
    xyz: Annotated[np.ndarray, F(unit="m", frame="model", dtype="float32", shape=(None, 3),
                                 finite=True, doc="the model's points")]


@message("pad.ScanRequest", 1)
class ScanRequest:
    """The registrar asks for the assembled part to be scanned after step ``step``; the header's
    source time is when the step was recognized as finished (sensor clock: the source time of its
    ``pad.RecognizedStep``, the frame that closed it): the assembly as it was then is scanned (the
    dissertation's demonstrator puts it on the Lazy Susan when the step is done)."""

    step: Annotated[int, F(doc="recognized step index", ge=0)]
    reference: Annotated[str, F(doc="the reference part the assembly is built on (P2)")]


@message("pad.AssemblyStateEstimate", 1)
class AssemblyStateEstimate:
    """The assembly state S_i after step i (Eq. 5.8-5.11), or why there is none."""

    step: Annotated[int, F(doc="recognized step index", ge=0)]
    part1: Annotated[str, F(doc="the part acted on")]
    part2: Annotated[str, F(doc="the reference part")]
    ok: Annotated[bool, F(doc="False: no state, see reason")]
    reason: Annotated[str, F(doc="why it failed ('' when ok)")]
    S: Annotated[np.ndarray, F(unit="m", frame="part2", dtype="float64", shape=(4, 4),
                               finite=True, doc="pose of part1 in part2's frame (identity "
                                                "when not ok)")]
    fitness: Annotated[float, F(unit="1", doc="part registration: share of points matched", ge=0.0,
                                le=1.0)]
    rmse: Annotated[float, F(unit="m", doc="part registration inlier RMS", ge=0.0)]
    ambiguous: Annotated[list[str], F(doc="angles a symmetric part leaves undetermined")]
    equation: Annotated[str, F(doc="'5.10' (same models as the step before) or '5.11'")]
    time_s: Annotated[float, F(unit="s", doc="registration time", ge=0.0)]
    reference_model: Annotated[str, F(doc="the model registered as the reference: part2's Lazy "
                                          "Susan scan, or CP_k, the assembled model of step k "
                                          "carried forward (Table 5.4)")] = ""


@message("pad.ScriptStep", 1)
class ScriptStep:
    """One compiled Σ_i = ⟨A, T, P1, P2, S⟩ (Eq. 5.7) as JSON text of the script file's step."""

    index: Annotated[int, F(doc="step index", ge=0)]
    step_json: Annotated[str, F(doc="the step exactly as in the script file (pad.SkillScript)")]
    ok: Annotated[bool, F(doc="False: the step failed (the reason is in the JSON)")]
