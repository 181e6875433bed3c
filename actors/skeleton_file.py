"""skeleton_file: a recorded Kinect skeleton as a live source (UTKinect, MSR text layouts).

Keys out: ``pad/sensor/skeleton``. Publishes each recorded frame as a ``pad.SkeletonFrame`` with
the arm angles computed from the positions exactly as for the simulated Kinect, spaced by the
frames' ids at ``fps`` (× ``speed``; 0 = as fast as possible).
"""
from __future__ import annotations

import asyncio
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pad import schemas as S
from pad.core.kinect import arm_angles
from pad.core.skeleton_io import frame_times, read

from .runtime import Node


@dataclass(frozen=True)
class Config:
    path: str = ""                # skeleton file
    layout: str = "utkinect"      # utkinect | msr-action3d | msr-daily
    fps: float = 30.0             # [Hz] nominal frame rate of the recording
    speed: float = 1.0            # × real time; 0 = as fast as possible
    key: str = "pad/sensor/skeleton"
    t0_ns: int = 1_700_000_000_000_000_000

    def __post_init__(self):
        if not self.path:
            raise ValueError("path: the skeleton file to play is required")
        if not Path(self.path).is_file():
            raise ValueError(f"path: {self.path}: no such file")


async def run(node: Node, cfg: Config) -> None:
    seq = read(cfg.path, cfg.layout)
    joints = seq.joints.astype(np.float32)
    angles = arm_angles(joints).astype(np.float32)
    times = frame_times(seq.frame_ids, cfg.fps)
    pub = node.publisher(cfg.key, S.SkeletonFrame)
    if not await node.started():
        return
    tracked = np.ones(20, bool)
    loop_time = asyncio.get_running_loop().time
    t_wall0 = loop_time()
    for i in range(len(joints)):
        if cfg.speed and pub.catching_up:   # a restart regenerating what was sent: no pause
            t_wall0 = loop_time() - times[i] / cfg.speed
        elif cfg.speed and not await node.sleep(t_wall0 + times[i] / cfg.speed - loop_time()):
            return
        if node.stopping:
            return
        pub.put(S.SkeletonFrame(joints=joints[i], tracked=tracked, arm_angles=angles[i]),
                t_src=cfg.t0_ns + int(times[i] * 1e9))
