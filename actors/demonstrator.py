"""demonstrator: the simulated human. Performs a scenario and publishes the truth of it.

Keys out: ``pad/truth/body`` (100 Hz), ``pad/truth/segment`` (when each action ends),
``pad/truth/objects`` (25 Hz). Sensor actors observe the body; only evaluation reads the rest.
The scenario is rendered before the actor reports ready, then played at ``speed`` × real time
(0 = as fast as the bus takes it) on a sensor clock starting at ``t0_ns``.
"""
from __future__ import annotations

import asyncio
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from pad import schemas as S
from pad.core.anthropometry import subject_set
from pad.sims import scenario as sc

from .runtime import Node


@dataclass(frozen=True)
class Config:
    scenario: str = "pad"            # pad | four-step | fine | pad-actions | breakfast
    subject: str = "fine:1"          # breakfast:ID, fine:ID or random:N:SEED (first subject used)
    seed: int = 0
    repeats: int = 1                 # each action at least this often (fine, pad-actions, breakfast)
    speed: float = 1.0               # × real time; 0 = as fast as possible
    t0_ns: int = 1_700_000_000_000_000_000   # [ns] sensor clock at the scenario start
    wait_for_models: str = ""        # comma-separated actors whose pre-task models (the Lazy Susan
    #                                  templates, 4.3.1) must be learned before the demonstration
    #                                  begins (their pad/models/<actor> token); "" = begin at once

    def __post_init__(self):
        if self.scenario not in sc.SCENARIOS:
            raise ValueError(f"scenario {self.scenario!r} is not one of {', '.join(sc.SCENARIOS)}")
        subjects = subject_set(self.subject)
        if not subjects:
            raise ValueError(f"subject {self.subject!r} names no subject")
        if self.speed < 0:
            raise ValueError(f"speed must be ≥ 0, got {self.speed}")
        if self.repeats < 1:
            raise ValueError(f"repeats must be ≥ 1, got {self.repeats}")


def render(cfg: Config) -> sc.Timeline:
    rng = np.random.default_rng(cfg.seed)
    steps, side = sc.steps_for(cfg.scenario, rng, cfg.repeats)
    return sc.render(steps, subject_set(cfg.subject)[0], cfg.seed, side=side)


async def run(node: Node, cfg: Config) -> None:
    body = node.publisher("pad/truth/body", S.BodyState)
    seg_pub = node.publisher("pad/truth/segment", S.ActionSegment)
    obj_pub = node.publisher("pad/truth/objects", S.ObjectPoses)
    tl = await asyncio.get_running_loop().run_in_executor(None, render, cfg)
    joints = sc.kinect_joints(tl)
    if not await node.started():
        return
    if not await node.wait_for_models(n.strip() for n in cfg.wait_for_models.split(",")):
        return
    dt_ns = int(round(1e9 / tl.rate))
    ends = {int(round(s.t1 * tl.rate)): s for s in tl.segments}
    loop_time = asyncio.get_running_loop().time
    t_wall0 = loop_time()
    for i in range(tl.n):
        if node.stopping:
            return
        t_src = cfg.t0_ns + i * dt_ns
        body.put(S.BodyState(subject=tl.subject.id, side=tl.side, q_right=tl.q_right[i],
                             q_left=tl.q_left[i], fingers=tl.fingers[i], force=tl.force[i],
                             joints=joints[i]), t_src=t_src)
        if i % int(tl.rate // 25) == 0:
            quat = Rotation.from_euler("z", tl.obj_yaw[i][:, None]).as_quat()
            obj_pub.put(S.ObjectPoses(names=list(tl.objects), pos=tl.obj_pos[i], quat=quat),
                        t_src=t_src)
        if i in ends:
            s = ends[i]
            seg_pub.put(S.ActionSegment(step=s.step, action=s.action, target=s.target,
                                        tool=s.tool or "", part2=s.part2 or "",
                                        t_start=cfg.t0_ns + int(s.t0 * 1e9),
                                        t_end=cfg.t0_ns + int(s.t1 * 1e9)), t_src=t_src)
        if cfg.speed and body.catching_up:   # a restart regenerating what was sent: no pause
            t_wall0 = loop_time() - (i + 1) / tl.rate / cfg.speed
        elif cfg.speed:
            await node.sleep(t_wall0 + (i + 1) / tl.rate / cfg.speed - loop_time())
        elif i % 64 == 0:
            await node.sleep(0)
