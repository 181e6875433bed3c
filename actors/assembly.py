"""The assembly half of PAD (ch. 5): the Lazy Susan scanner (simulated), the registrar and the
skill-script compiler. Thin shells over :mod:`pad.sims.scans`, :mod:`pad.core.assembly` and
:mod:`pad.core.script`.

``scanner`` (simulated device) — keys in ``pad/control/scan``, ``pad/truth/objects``; key out
``pad/sensor/model``: first a 3D model of every part of ``parts``, then, on each request, the
assembled part built on the requested reference (every part resting on it, at its true pose at
the request's source time: when the step was recognized as finished).

``registrar`` — keys in ``pad/recog/step``, ``pad/sensor/model``; keys out ``pad/control/scan``
(after each recognized step) and ``pad/recog/state`` (the state, or why there is none).

``compiler`` — keys in ``pad/recog/step``, ``pad/recog/state``; key out ``pad/script/step``;
writes the whole script to ``out`` after every step (so the file is complete whenever the graph
stops).
"""
from __future__ import annotations

import json
from collections import deque
from dataclasses import dataclass

import numpy as np

from pad import schemas as S

from .runtime import Node


HISTORY_S = 60.0   # [s] of scene poses (25 Hz) the scanner keeps to scan a finished step


@dataclass(frozen=True)
class ScannerConfig:
    parts: str = "red board,bolt,nut,screw"   # parts scanned before the task
    seed: int = 0


@dataclass(frozen=True)
class RegistrarConfig:
    reference: str = "red board"   # the reference part P2 the assembly is built on (Table 5.4)
    seed: int = 0


@dataclass(frozen=True)
class CompilerConfig:
    out: str = "pad-out/demo/script.json"


def _attached(reference: str, names, pos, quat) -> dict[str, np.ndarray]:
    """Every part resting on ``reference`` (within its footprint, up to 10 cm above it), as a
    pose in the reference's frame."""
    from scipy.spatial.transform import Rotation

    from pad.sims import catalog

    T = {}
    for n, p, q in zip(names, pos, quat):
        M = np.eye(4)
        M[:3, :3] = Rotation.from_quat(q).as_matrix()
        M[:3, 3] = p
        T[n] = M
    if reference not in T:
        raise ValueError(f"reference part {reference!r} is not in the scene")
    inv = np.linalg.inv(T[reference])
    sx, sy, sz = catalog.get(reference).size
    out = {}
    for n, M in T.items():
        if n == reference or catalog.get(n).kind != "part":
            continue
        rel = inv @ M
        x, y, z = rel[:3, 3]
        if abs(x) <= sx / 2 + 0.01 and abs(y) <= sy / 2 + 0.01 and -0.06 <= z <= sz + 0.1:
            out[n] = rel
    return out


async def run_scanner(node: Node, cfg: ScannerConfig) -> None:
    from pad.sims import scans

    rng = np.random.default_rng([cfg.seed, 11])
    cam = scans.scanner_camera()
    pub = node.publisher("pad/sensor/model", S.ModelCloud)
    node.subscribe("pad/control/scan", S.ScanRequest)
    node.subscribe("pad/truth/objects", S.ObjectPoses)
    # the scene's recent history: a request scans the assembly as it was when the step was
    # recognized as finished (the request's source time), not as it is when the request
    # arrives seconds later
    history: deque = deque(maxlen=int(HISTORY_S * 25))
    requests: list = []         # scan requests not yet answered (in order)

    def take(hdr, msg) -> None:
        if isinstance(msg, S.ObjectPoses):
            history.append((hdr.t_src, msg))
        else:
            requests.append((hdr, msg))

    def scan_assembly(hdr, msg) -> None:
        if not history:
            return
        then = next((m for t, m in history if t >= hdr.t_src), history[-1][1])
        try:
            parts = _attached(msg.reference, then.names, then.pos, then.quat)
        except ValueError as e:
            node.reject(S.SchemaError(str(e), key="pad/control/scan", schema=msg.SCHEMA,
                                      field="reference"))
            return
        scan = scans.scan_assembly(msg.reference, parts, rng, cam)
        pub.put(S.ModelCloud(kind="assembly", name=msg.reference, step=msg.step,
                             xyz=scan.xyz.astype(np.float32)), t_src=hdr.t_src)

    try:
        if not await node.started():
            return
        for name in [n.strip() for n in cfg.parts.split(",") if n.strip()]:
            scan = scans.scan_part(name, rng, cam)
            pub.put(S.ModelCloud(kind="part", name=name, step=-1,
                                 xyz=scan.xyz.astype(np.float32)))
            for _key, hdr, msg in node.drain():   # the inbox taken between scans: seconds of
                take(hdr, msg)                    # scanning must not block Zenoh's thread
            if not await node.sleep(0):           # a stop between scans ends it, not the
                return                            # serve's grace period 5 s later
        # the requests queued one at a time, a stop heard between them (a scan is 1–3 s; at
        # --speed max a Ctrl-C'd demo waited for six of them)
        while requests and not node.stopping:
            scan_assembly(*requests.pop(0))
        async for _key, hdr, msg in node.messages(drain_on_stop=False):
            take(hdr, msg)
            while requests and not node.stopping:
                scan_assembly(*requests.pop(0))
    finally:
        cam.close()


async def run_registrar(node: Node, cfg: RegistrarConfig) -> None:
    from pad.core.assembly import StateEstimator

    est = StateEstimator(cfg.seed)
    scan = node.publisher("pad/control/scan", S.ScanRequest)
    out = node.publisher("pad/recog/state", S.AssemblyStateEstimate)
    node.subscribe("pad/recog/step", S.RecognizedStep)
    node.subscribe("pad/sensor/model", S.ModelCloud)
    await node.ready()
    # a step and its scan meet here in either order (a replayed scan may come before the step
    # is recognized again); steps are estimated in order (Eq. 5.1-5.3 carry CP_i forward)
    steps: dict[int, tuple[S.RecognizedStep, int]] = {}
    scans: dict[int, np.ndarray] = {}
    following = 0   # the next step to estimate: strictly in order (a state builds on the last)
    async for _key, hdr, msg in node.messages():
        if isinstance(msg, S.RecognizedStep):
            steps[msg.index] = (msg, hdr.t_src)
            # scanned when the recognizer knew the step was over (the frame that closed it, the
            # step message's source time), as a live scanner asked then would: at the step's
            # last detected frame the action may not be done (a hammered bolt sinks at the last
            # stroke, and that frame can be the stroke: 34 mm off in pad eval script run 106)
            scan.put(S.ScanRequest(step=msg.index, reference=cfg.reference), t_src=hdr.t_src)
        elif msg.kind == "part":
            est.add_model(msg.name, msg.xyz)
        else:
            scans[msg.step] = msg.xyz
        while following in steps and following in scans:
            (step, t_src), xyz = steps.pop(following), scans.pop(following)
            following += 1
            part1 = step.part if step.part != cfg.reference else ""
            r = est.estimate(step.index, part1, cfg.reference, xyz)
            if step.part == cfg.reference:
                r["reason"] = (f"the recognized part is the reference part {cfg.reference!r} "
                               "itself: nothing was assembled to it")
            out.put(S.AssemblyStateEstimate(
                step=step.index, part1=step.part, part2=cfg.reference, ok=r["ok"],
                reason=r["reason"], S=np.asarray(r["S"], float), fitness=r["fitness"],
                rmse=r["rmse"], ambiguous=r["ambiguous"], equation=r["equation"],
                time_s=r["time_s"], reference_model=r["reference_model"]), t_src=t_src)


async def run_compiler(node: Node, cfg: CompilerConfig) -> None:
    from pad.core.script import ScriptCompiler, decision_confidence

    comp = ScriptCompiler({"written_by": "pad compiler actor"})
    pub = node.publisher("pad/script/step", S.ScriptStep)
    node.subscribe("pad/recog/step", S.RecognizedStep)
    node.subscribe("pad/recog/state", S.AssemblyStateEstimate)
    await node.ready()
    async for _key, hdr, msg in node.messages():
        if isinstance(msg, S.RecognizedStep):
            done = comp.step(msg.index, msg.action, msg.tool, msg.part, "", msg.t_start,
                             msg.t_end, decision_confidence(msg.confidence, msg.high_level_p))
        else:
            done = comp.state(msg.step, msg.ok, msg.reason, msg.S, msg.fitness, msg.rmse,
                              msg.ambiguous, msg.part2)
        if done is not None:
            pub.put(S.ScriptStep(index=done.index, step_json=json.dumps(done.to_dict()),
                                 ok=done.status == "ok"), t_src=hdr.t_src)
            comp.script.write(cfg.out)
