"""Object recognition evaluation: ``pad eval objects`` (Tables 3.2, 4.2, 5.1; Figs. 3.11, 4.9, 5.7).

Protocol. Templates are captured on the Lazy Susan as 4.3.1 prescribes (2 views of a symmetric
object, 4 of any other) by the same simulated Kinect (640×480, its depth noise) that then looks at
the table from 45° above (:func:`pad.sims.rgbd.scene_camera`). Each object is then put on the
table, at a random place and turn, in three conditions:

- ``clean``: alone;
- ``clutter``: with two look-alikes — the object's main primitive alone or resized by 25–35 % in
  one dimension, in its colour (for the red board: red blocks of other sizes, as in Figs. 4.9 (b),
  5.7 (c, d)) — and two other objects of the set;
- ``occlusion``: the clutter scene with the object 10–40 % hidden (measured by rendering) by the
  demonstrator's hand or, for a flat part, another board laid across it (Figs. 4.9 (a), 5.7 (a, b)).

The recognizer (:func:`pad.core.objects.recognize`) sees only the cloud. Its decision for the
object is the best detection that lies nearer the object than any other thing on the table;
none is "not detected". A look-alike or anything else that is detected where no object of that
class is counts as a false alarm. Breakfast objects (Table 3.2) are a separate set with their
own templates.

Same seed → the same scenes, hence the same numbers.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
import pybullet

from pad.core import objects as OB
from pad.core import pointcloud as pc
from pad.sims import catalog, rgbd, scans
from pad.sims.scenario import TABLE_HEIGHT

from . import report

__all__ = ["CONDITIONS", "PART_SET", "BREAKFAST_SET", "Scene", "build_library", "make_scene",
           "evaluate_objects", "evaluate_set"]

CONDITIONS = ("clean", "clutter", "occlusion")
PART_SET = tuple(n for n, o in catalog.CATALOG.items() if o.kind in ("part", "tool"))
BREAKFAST_SET = tuple(n for n, o in catalog.CATALOG.items() if o.kind == "breakfast")
WIDTH, HEIGHT = 640, 480                 # a Kinect v1's depth image
AREA_X, AREA_Y = (0.34, 0.66), (-0.24, 0.24)   # [m] where objects go, in the scene camera's view
OCCLUSION_RANGE = (0.10, 0.40)           # share of the object hidden in the occlusion condition
HAND_RADIUS = 0.045                      # the renderer's hand sphere


@dataclass
class Placed:
    label: str          # the body's label in the camera
    cls: str | None     # the catalog class, or None for a look-alike / occluder
    T: np.ndarray       # 4×4 base pose in the world
    radius: float       # footprint radius [m]
    center: np.ndarray  # (3,) middle of the object in the world (for matching detections)
    role: str           # "target" | "lookalike" | "clutter" | "occluder"


@dataclass
class Scene:
    """A rendered evaluation scene: the cloud the recognizer sees and the truth of what is where."""

    xyz: np.ndarray
    rgb: np.ndarray
    T_world_camera: np.ndarray
    target: str
    condition: str
    objects: list[Placed]
    occluded: float      # share of the target hidden (0 unless occlusion)


# --- scene building ------------------------------------------------------------------------------

def _quat_z(yaw: float) -> list[float]:
    return [0.0, 0.0, float(np.sin(yaw / 2)), float(np.cos(yaw / 2))]


def _lookalikes(name: str, rng: np.random.Generator) -> list[list[catalog.Primitive]]:
    """Two look-alikes of ``name``: its largest primitive alone, or (for a single-primitive
    object) resized by 25–35 % in one dimension, in the object's colour."""
    prims = catalog.shapes(name)
    color = catalog.get(name).color

    def volume(p):
        return p.dims[0] * p.dims[1] * p.dims[2] if p.kind == "box" else p.dims[0] ** 2 * p.dims[1]

    main = max(prims, key=volume)
    out = []
    for k in range(2):
        f = rng.uniform(1.25, 1.35) if k == 0 else 1 / rng.uniform(1.25, 1.35)
        if main.kind == "box":
            d = list(main.dims)
            axis = int(rng.integers(0, 2 if k == 0 else 3))
            d[axis] *= f
            z = d[2] / 2
            out.append([catalog.Primitive("box", tuple(d), (0.0, 0.0, z), color)])
        else:
            r, length, ax = main.dims
            if rng.uniform() < 0.5:
                r *= f
            else:
                length *= f
            z = length / 2 if ax == "z" else r
            out.append([catalog.Primitive("cyl", (r, length, ax), (0.0, 0.0, z), color)])
        if len(prims) > 1 and k == 0:   # a composite: its main part alone, unresized
            p = main
            z = p.dims[2] / 2 if p.kind == "box" else (p.dims[1] / 2 if p.dims[2] == "z"
                                                       else p.dims[0])
            out[-1] = [catalog.Primitive(p.kind, p.dims, (0.0, 0.0, z), color)]
    return out


def _remove_body(cam: rgbd.RGBDCamera, label: str) -> None:
    body = cam.bodies.pop(label, None)
    if body is not None:
        pybullet.removeBody(body, physicsClientId=cam.client)


def _place_free(rng, radius: float, placed: list[Placed], gap: float = 0.02,
                tries: int = 200) -> tuple[np.ndarray, float] | None:
    for _ in range(tries):
        p = np.array([rng.uniform(*AREA_X), rng.uniform(*AREA_Y), TABLE_HEIGHT])
        if all(np.linalg.norm(p[:2] - q.T[:2, 3]) > radius + q.radius + gap for q in placed):
            return p, float(rng.uniform(0, 2 * np.pi))
    return None


def _ensure(cam: rgbd.RGBDCamera, name: str, label: str | None = None) -> str:
    label = label or name
    if label not in cam.bodies:
        cam.add_object(name, label)
    return label


def _count_above(cam, T_wc, rng, keep, target: "Placed") -> np.ndarray:
    """World points of the target seen: over its footprint, higher above the table than the
    recognizer's cut (so table noise does not count), and not ``keep``-excluded."""
    xyz, _ = cam.capture(T_wc, rng)
    pw = pc.transform(T_wc, xyz)
    near = np.linalg.norm(pw[:, :2] - target.T[:2, 3], axis=1) < target.radius + 0.01
    return pw[near & (pw[:, 2] > TABLE_HEIGHT + OB.RecognizerConfig().min_height) & keep(pw)]


def make_scene(cam: rgbd.RGBDCamera, target: str, condition: str, rng: np.random.Generator,
               object_set: tuple[str, ...]) -> Scene:
    """Render one evaluation scene of ``target`` in ``condition`` (see the module docstring).
    Bodies this adds are removed or hidden again before it returns."""
    if condition not in CONDITIONS:
        raise ValueError(f"condition {condition!r} is not one of {', '.join(CONDITIONS)}")
    T_wc = rgbd.scene_camera()
    placed: list[Placed] = []
    temp: list[str] = []
    o = catalog.get(target)

    def put(label, cls, dims_xy, height, role, pos_yaw=None):
        r = rgbd.footprint(dims_xy)
        py = pos_yaw or _place_free(rng, r, placed)
        if py is None:
            return None
        p, yaw = py
        T = scans.pose(p, yaw)
        cam.place(label, p, _quat_z(yaw))
        item = Placed(label, cls, T, r, p + [0, 0, height / 2], role)
        placed.append(item)
        return item

    try:
        put(_ensure(cam, target), target, o.size[:2], o.size[2], "target")
        if condition in ("clutter", "occlusion"):
            for k, prims in enumerate(_lookalikes(target, rng)):
                label = f"lookalike{k}"
                cam.add_primitives(label, prims)
                temp.append(label)
                ext = np.array([_prim_extent(p) for p in prims]).max(0)
                put(label, None, ext[:2], ext[2], "lookalike")
            others = [n for n in object_set if n != target]
            for n in rng.choice(others, size=min(2, len(others)), replace=False):
                on = catalog.get(str(n))
                put(_ensure(cam, str(n)), str(n), on.size[:2], on.size[2], "clutter")
        occluded = 0.0
        if condition == "occlusion":
            occluded = _occlude(cam, T_wc, rng, placed[0], placed)
        xyz, rgb = cam.capture(T_wc, rng)
    finally:
        for p in placed:
            if p.label in temp or p.label == "hand":
                continue
            cam.hide(p.label)
        for label in temp:
            _remove_body(cam, label)
        cam.place_hand(None)
    return Scene(xyz, rgb, T_wc, target, condition, placed, occluded)


def _prim_extent(p: catalog.Primitive) -> np.ndarray:
    if p.kind == "box":
        return np.array(p.dims, float)
    r, length, ax = p.dims
    return np.array([length, 2 * r, 2 * r]) if ax == "x" else np.array([2 * r, 2 * r, length])


def _occlude(cam, T_wc, rng, target: Placed, placed: list[Placed]) -> float:
    """Hide 10–40 % of the target behind the hand sphere or (a flat part, half of the time)
    another board laid across it; returns the hidden share, measured by rendering the target
    alone and with the occluder. The occluder is appended to ``placed`` and left in place."""
    o = catalog.get(target.cls)
    others = [p for p in placed if p is not target]
    for p in others:            # measure with the target alone
        cam.hide(p.label)
    n_alone = max(len(_count_above(cam, T_wc, rng, lambda pw: np.ones(len(pw), bool), target)),
                  1)
    size = max(float(max(o.size[:2])), 0.03)
    use_board = o.size[2] <= 0.03 and rng.uniform() < 0.5
    if use_board:
        board = str(rng.choice([b for b in ("blue board", "long board", "red board")
                                if b != target.cls]))
        label = _ensure(cam, board, f"occluder:{board}")
        bo = catalog.get(board)
    goal = rng.uniform(*OCCLUSION_RANGE)
    cam_pos = T_wc[:3, 3]
    best = None
    for _ in range(12):
        if use_board:
            yaw = float(rng.uniform(0, 2 * np.pi))
            ang = rng.uniform(0, 2 * np.pi)
            shift = rng.uniform(0.3, 0.9) * 0.5 * (size + max(bo.size[:2]))
            pos = target.T[:3, 3] + [shift * np.cos(ang), shift * np.sin(ang), o.size[2] + 0.001]
            cam.place(label, pos, _quat_z(yaw))
            R_inv, half = np.linalg.inv(scans.pose(pos, yaw)), np.array(bo.size) / 2

            def unhidden(pw, R_inv=R_inv, half=half):
                loc = pc.transform(R_inv, pw) - [0, 0, half[2]]
                return ~np.all(np.abs(loc) <= half + 0.003, axis=1)
        else:
            c = target.center
            u = (cam_pos - c) / np.linalg.norm(cam_pos - c)
            side = np.cross(u, rng.normal(size=3))
            side /= np.linalg.norm(side)
            pos = (c + rng.uniform(0.08, 0.45) * u
                   + rng.uniform(0.0, HAND_RADIUS + 0.5 * size) * side)
            pos[2] = max(pos[2], TABLE_HEIGHT + HAND_RADIUS + 0.01)
            yaw = 0.0
            cam.place_hand(pos)

            def unhidden(pw, pos=pos):
                return np.linalg.norm(pw - pos, axis=1) > HAND_RADIUS + 0.004
        hidden = float(np.clip(1 - len(_count_above(cam, T_wc, rng, unhidden, target)) / n_alone,
                               0, 1))
        inside = OCCLUSION_RANGE[0] <= hidden <= OCCLUSION_RANGE[1]
        score = (0.0 if inside else 1.0) + abs(hidden - goal)
        if best is None or score < best[0]:
            best = (score, pos, yaw, hidden)
        if inside and abs(hidden - goal) < 0.08:
            break
    _, pos, yaw, hidden = best
    if use_board:
        cam.place(label, pos, _quat_z(yaw))
        placed.append(Placed(label, board, scans.pose(pos, yaw), rgbd.footprint(bo.size[:2]),
                             pos + [0, 0, bo.size[2] / 2], "occluder"))
        cam.place_hand(None)
    else:
        cam.place_hand(pos)
        placed.append(Placed("hand", None, scans.pose(pos), HAND_RADIUS, pos, "occluder"))
    for q in others:            # everything back
        cam.place(q.label, q.T[:3, 3], _quat_z(float(np.arctan2(q.T[1, 0], q.T[0, 0]))))
    return hidden


# --- scoring -------------------------------------------------------------------------------------

def _decide(scene: Scene, dets: list[OB.Detection]) -> tuple[str, int]:
    """(decision for the target, false alarms). A detection of a class that stands on the table
    near its pose (within half that object's size + 3 cm) is that object's; any other goes to
    the nearest thing (its explained points' centroid within 5 cm of the thing's footprint). The
    target's decision is its own class if so detected, else the best other detection that went
    to it, else "not detected". A detection that is nobody's, or that went to a thing of another
    class (a look-alike, a neighbour), is a false alarm."""
    things = [p for p in scene.objects if p.label != "hand"]
    own, other, false_alarms = False, [], 0
    for d in dets:
        mine = [p for p in things if p.cls == d.name and np.linalg.norm(
            d.position[:2] - p.T[:2, 3]) < 0.5 * max(catalog.get(p.cls).size) + 0.03]
        if mine:
            own |= mine[0].role == "target"
            continue
        dist = [np.linalg.norm(d.centroid[:2] - p.center[:2]) - p.radius for p in things]
        k = int(np.argmin(dist))
        if dist[k] <= 0.05 and things[k].role == "target":
            other.append(d)
        else:
            false_alarms += 1
    if own:
        return scene.target, false_alarms
    if other:
        return max(other, key=lambda d: d.score).name, false_alarms
    return OB.NOT_DETECTED, false_alarms


OCCLUSION_BINS = ((0.0, 0.2), (0.2, 0.3), (0.3, 1.01))


def _bins(occl: list[tuple[float, bool]]) -> dict:
    """Accuracy of the occlusion scenes by the share of the object hidden."""
    out = {}
    for lo, hi in OCCLUSION_BINS:
        hits = [ok for o, ok in occl if lo <= o < hi]
        out[f"{lo:.1f}-{min(hi, 1.0):.1f}"] = ({"accuracy": round(float(np.mean(hits)), 3),
                                                "n": len(hits)} if hits else {"accuracy": None,
                                                                               "n": 0})
    return out


def build_library(cam: rgbd.RGBDCamera, names, rng: np.random.Generator,
                  seed: int = 0) -> OB.TemplateLibrary:
    """Templates of ``names`` captured on the Lazy Susan by ``cam`` (4.3.1)."""
    return OB.TemplateLibrary.from_views(scans.template_captures(list(names), rng, cam), seed=seed)


def evaluate_set(object_set: tuple[str, ...], seed: int, scenes_per_object: int,
                 progress: Callable[[str], None] = lambda s: None,
                 conditions: tuple[str, ...] = CONDITIONS) -> dict:
    """One object set's evaluation: per condition and overall, the confusion (rows: true object,
    columns: decision + "not detected"), per-object and mean accuracy, false alarms and times."""
    for c in conditions:
        if c not in CONDITIONS:
            raise ValueError(f"condition {c!r} is not one of {', '.join(CONDITIONS)}")
    if scenes_per_object < 1:
        raise ValueError(f"scenes_per_object must be ≥ 1, got {scenes_per_object}")
    t_start = time.perf_counter()
    cam = rgbd.RGBDCamera(WIDTH, HEIGHT)
    try:
        progress(f"templates of {len(object_set)} objects")
        lib = build_library(cam, object_set, np.random.default_rng([seed, 0]), seed)
        classes = tuple(object_set)
        n = len(classes)
        conf = {c: np.zeros((n, n + 1), int) for c in conditions}
        alarms = {c: 0 for c in conditions}
        occl: list[float] = []
        times: list[float] = []
        for i, name in enumerate(classes):
            for ci, cond in enumerate(conditions):
                for k in range(scenes_per_object):
                    rng = np.random.default_rng([seed, 1 + i, ci, k])
                    scene = make_scene(cam, name, cond, rng, object_set)
                    t0 = time.perf_counter()
                    dets = OB.recognize(scene.xyz, scene.rgb, scene.T_world_camera, lib,
                                        seed=seed + k)
                    times.append(time.perf_counter() - t0)
                    decision, fa = _decide(scene, dets)
                    j = classes.index(decision) if decision in classes else n
                    conf[cond][i, j] += 1
                    alarms[cond] += fa
                    if cond == "occlusion":
                        occl.append((scene.occluded, decision == name))
                    progress(f"{name} / {cond} {k + 1}/{scenes_per_object}: {decision}")
    finally:
        cam.close()
    total = sum(conf.values())
    per_cond = {c: {**report.summary(conf[c], classes), "false_alarms": alarms[c]}
                for c in conditions}
    overall = report.summary(total, classes)
    return {
        "classes": list(classes),
        "decisions": list(classes) + [OB.NOT_DETECTED],
        "conditions": per_cond,
        "overall": overall,
        "confusion": overall["confusion"],
        "accuracy": overall["accuracy"],
        "mean_accuracy": overall["mean_accuracy"],
        "per_object_condition": {name: {c: per_cond[c]["accuracy"][name] for c in conditions}
                                 for name in classes},
        "occluded_share": ({"mean": round(float(np.mean([o for o, _ in occl])), 3),
                            "min": round(float(np.min([o for o, _ in occl])), 3),
                            "max": round(float(np.max([o for o, _ in occl])), 3)}
                           if occl else None),
        "occlusion_bins": _bins(occl),
        "recognition_time_s": {"median": round(float(np.median(times)), 3),
                               "max": round(float(np.max(times)), 3)},
        "scenes": int(total.sum()),
        "wall_time_s": round(time.perf_counter() - t_start, 1),
    }


def evaluate_objects(seed: int = 0, scenes_per_object: int = 5,
                     progress: Callable[[str], None] = lambda s: None,
                     breakfast: bool = True) -> dict:
    """Recognition accuracy of the parts and tools (Tables 4.2, 5.1) and, separately, of the
    breakfast objects (Table 3.2), clean / in clutter / under occlusion. Plain JSON-able."""
    out = {"seed": seed, "scenes_per_object": scenes_per_object,
           "camera": {"width": WIDTH, "height": HEIGHT, "pose": "scene_camera (45° down)"},
           "parts_tools": evaluate_set(PART_SET, seed, scenes_per_object, progress)}
    if breakfast:
        out["breakfast"] = evaluate_set(BREAKFAST_SET, seed, scenes_per_object, progress)
    return out
