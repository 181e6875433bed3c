"""Object tracks across scene scans: a detection per scan is not enough, because the recognizer
misses objects now and then (a hand over them, a noisy view) and finds only objects resting on the
table (3.4.2: "the objects are recognized when they are put on the table").

A track keeps its label while detections of its class come within ``radius`` of it. A track
that is not detected in a scan is *checked against the scene's depth*: its template, placed at its
last pose, is either still supported by the scene (a detection was missed), hidden behind
something nearer (occluded: unknown), or *contradicted* — the camera sees the table through where
the object was — and only then is the object gone from its place (picked up: a tool in the hand, a
part being carried). This is the evidence the action recognizer's "vanished from the table" cue
needs; a flickering detector alone would make every missed scan look like a pick-up.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .objects import TemplateLibrary, _SceneDepth


@dataclass
class Track:
    label: str
    cls: str
    T_world_object: np.ndarray
    fitness: float
    rmse: float
    detected: bool = True       # detected in the latest scan (else kept by the depth check)


class ObjectTracks:
    def __init__(self, radius: float = 0.12, gone_share: float = 0.5, tolerance: float = 0.006):
        self.radius, self.gone_share, self.tolerance = radius, gone_share, tolerance
        self.tracks: dict[str, Track] = {}
        self._count: dict[str, int] = {}

    def update(self, detections, scene_xyz: np.ndarray, T_world_camera: np.ndarray,
               library: TemplateLibrary) -> list[Track]:
        """``detections``: objects with ``name``, ``T_world_object``, ``fitness``, ``rmse``
        (:class:`pad.core.objects.Detection`). Returns the live tracks, labels stable."""
        matched: set[str] = set()
        for d in detections:
            p = np.asarray(d.T_world_object)[:3, 3]
            best, dist = None, self.radius
            for lab, t in self.tracks.items():
                if t.cls == d.name and lab not in matched:
                    e = float(np.linalg.norm(t.T_world_object[:3, 3] - p))
                    if e <= dist:
                        best, dist = lab, e
            if best is None:
                self._count[d.name] = self._count.get(d.name, 0) + 1
                best = f"{d.name}#{self._count[d.name]}"
            self.tracks[best] = Track(best, d.name, np.asarray(d.T_world_object, float),
                                      float(d.fitness), float(d.rmse))
            matched.add(best)
        missing = [lab for lab in self.tracks if lab not in matched]
        if missing:
            depth = _SceneDepth(np.asarray(scene_xyz, float))
            T_cw = np.linalg.inv(np.asarray(T_world_camera, float))
            for lab in missing:
                t = self.tracks[lab]
                xyz = library.template(t.cls).xyz
                p = (xyz @ t.T_world_object[:3, :3].T + t.T_world_object[:3, 3])
                p = p @ T_cw[:3, :3].T + T_cw[:3, 3]
                c = depth.classify(p, self.tolerance)
                judged = int((c == 0).sum() + (c == 1).sum())
                if judged and (c == 1).sum() / judged >= self.gone_share:
                    del self.tracks[lab]          # the table is seen through it: gone
                else:
                    t.detected = False            # missed or hidden: still there
        return list(self.tracks.values())
