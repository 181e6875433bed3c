"""What the recognizers publish, level by level (Fig. 3.2 / 4.5), on ``pad/recog/...`` keys."""
from __future__ import annotations

from typing import Annotated

import numpy as np

from ._model import F, message


@message("pad.ObjectDetections", 1)
class ObjectDetections:
    """The objects recognized in one scene cloud (3.3.1, 4.3.1, 5.4.1)."""

    labels: Annotated[list[str], F(doc="instance labels, stable across scans (track ids)")]
    classes: Annotated[list[str], F(doc="recognized class of each instance (sims.catalog names)")]
    T_world_object: Annotated[np.ndarray, F(unit="m", frame="world", dtype="float64",
                                            shape=(None, 4, 4), finite=True,
                                            doc="pose of each object's base frame")]
    fitness: Annotated[np.ndarray, F(dtype="float64", shape=(None,), ge=0.0, le=1.0,
                                     doc="share of the template's points matched")]
    rmse: Annotated[np.ndarray, F(unit="m", dtype="float64", shape=(None,), ge=0.0,
                                  doc="inlier RMS distance of the template to the scene")]
    vocabulary: Annotated[list[str], F(doc="the classes P(O | ψ_o) is over")]
    posterior: Annotated[np.ndarray, F(dtype="float64", shape=(None, None), ge=0.0, le=1.0,
                                       doc="P(O | ψ_o) of each detection over the vocabulary, "
                                           "from the recognizer's measured confusion")]


@message("pad.ActionLikelihoods", 1)
class ActionLikelihoods:
    """Low level (3.3.2): every action HMM's score of the window ending at this frame."""

    actions: Annotated[list[str], F(doc="action names, the order of the arrays")]
    loglik: Annotated[np.ndarray, F(dtype="float64", shape=(None,), finite=True,
                                    doc="log P(ψ_a | λ_j) of the 15-frame window")]
    threshold_loglik: Annotated[float, F(doc="the threshold model's log-likelihood")]
    likelihood: Annotated[np.ndarray, F(dtype="float64", shape=(None,), ge=0.0, le=1.0,
                                        doc="P(ψ_a | λ_j) normalised over the actions")]
    detected: Annotated[bool, F(doc="an action is under way (some model beats its threshold "
                                    "and the threshold model)")]


@message("pad.ActionPosterior", 1)
class ActionPosterior:
    """Mid level (Eq. 3.3 / 4.6): the Bayesian posterior with the object context."""

    actions: Annotated[list[str], F(doc="action names, the order of posterior")]
    posterior: Annotated[np.ndarray, F(dtype="float64", shape=(None,), ge=0.0, le=1.0,
                                       doc="P(A | ψ_a, ψ_p, ψ_t)")]
    part: Annotated[str, F(doc="the manipulated part ('' if none seen)")]
    tool: Annotated[str, F(doc="the tool in use ('' = N/A)")]
    decision: Annotated[str, F(doc="argmax action while detected, '' otherwise")]


@message("pad.RecognizedStep", 1)
class RecognizedStep:
    """A finished step (5.4.2: all HMMs low again): action, part, tool, when, how sure."""

    index: Annotated[int, F(doc="0, 1, 2, … in the order the steps ended", ge=0)]
    action: Annotated[str, F(doc="the decided action")]
    part: Annotated[str, F(doc="the manipulated part (P1 of Eq. 5.7); '' if none was seen")]
    tool: Annotated[str, F(doc="the tool used; '' = N/A")]
    t_start: Annotated[int, F(unit="ns", doc="first frame of the step, sensor clock", ge=0)]
    t_end: Annotated[int, F(unit="ns", doc="last frame of the step, sensor clock", ge=0)]
    windows: Annotated[int, F(doc="sliding windows the decision is over", ge=0)]
    low_level: Annotated[str, F(doc="what the HMMs alone decided")]
    confidence: Annotated[float, F(doc="share of the windows that voted for the action",
                                   ge=0.0, le=1.0)]
    actions: Annotated[list[str], F(doc="order of posterior")]
    posterior: Annotated[np.ndarray, F(dtype="float64", shape=(None,), ge=0.0, le=1.0,
                                       doc="mean Bayesian posterior over the step")]
