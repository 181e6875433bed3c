"""Simulated Kinect, glove, FlexiForce and AR-marker actors: each observes the truth as its device.

Keys in: ``pad/truth/body`` (and ``pad/truth/objects`` for the markers). Keys out:
``pad/sensor/skeleton`` (20 Hz), ``pad/sensor/glove`` and ``pad/sensor/force`` (100 Hz),
``pad/sensor/markers`` (25 Hz). Each is seeded (``seed`` plus the device's name), so the same truth
gives the same readings; the noise models are in :mod:`pad.sims.sensors`. A live device replaces
one of these by publishing the same schema on the same key.
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from pad import schemas as S
from pad.sims import markers as MK
from pad.sims import sensors as M

from .runtime import Node


@dataclass(frozen=True)
class Config:
    seed: int = 0
    truth_key: str = "pad/truth/body"
    out_key: str = ""     # "" = the device's documented key


def _rng(seed: int, device: str) -> np.random.Generator:
    return np.random.default_rng([seed, zlib.crc32(device.encode())])


async def run_kinect(node: Node, cfg: Config) -> None:
    model, T_wc = M.KinectModel(), M.camera_pose()
    rng = _rng(cfg.seed, "kinect")
    pub = node.publisher(cfg.out_key or "pad/sensor/skeleton", S.SkeletonFrame)
    node.subscribe(cfg.truth_key, S.BodyState)
    await node.ready()
    period = int(1e9 / model.rate_hz)
    next_t, last = None, None
    async for _k, hdr, body in node.messages():
        if next_t is not None and hdr.t_src < next_t:
            continue
        next_t = (hdr.t_src // period + 1) * period
        joints, tracked, angles = model.observe(body.joints, T_wc, rng, last)
        last = joints
        pub.put(S.SkeletonFrame(joints=joints, tracked=tracked, arm_angles=angles), t_src=hdr.t_src)


async def run_glove(node: Node, cfg: Config) -> None:
    model, rng = M.GloveModel(), _rng(cfg.seed, "glove")
    pub = node.publisher(cfg.out_key or "pad/sensor/glove", S.GloveFrame)
    node.subscribe(cfg.truth_key, S.BodyState)
    await node.ready()
    async for _k, hdr, body in node.messages():
        q = body.q_right if body.side == 1 else body.q_left
        pub.put(S.GloveFrame(angles=model.observe(body.fingers, q, rng)), t_src=hdr.t_src)


async def run_force(node: Node, cfg: Config) -> None:
    model, rng = M.ForceModel(), _rng(cfg.seed, "force")
    pub = node.publisher(cfg.out_key or "pad/sensor/force", S.ForceFrame)
    node.subscribe(cfg.truth_key, S.BodyState)
    await node.ready()
    async for _k, hdr, body in node.messages():
        force, valid = model.observe(body.force, rng)
        pub.put(S.ForceFrame(force=force, valid=valid), t_src=hdr.t_src)


async def run_markers(node: Node, cfg: Config) -> None:
    model, T_wc, rng = MK.MarkerModel(), MK.xtion_pose(), _rng(cfg.seed, "markers")
    pub = node.publisher(cfg.out_key or "pad/sensor/markers", S.MarkerPoses)
    node.subscribe(cfg.truth_key, S.BodyState)
    node.subscribe("pad/truth/objects", S.ObjectPoses)
    await node.ready()
    hands, layout, names = np.zeros((0, 3)), None, None
    async for key, hdr, msg in node.messages():
        if isinstance(msg, S.BodyState):
            hands = msg.joints[[7, 11]]     # Kinect hand joints: left, right
            continue
        if layout is None or msg.names != names:
            names, layout = msg.names, MK.marker_layout(tuple(msg.names))
        ids, pos, quat = model.observe(layout, msg.names, msg.pos, msg.quat, hands, T_wc, rng)
        pub.put(S.MarkerPoses(ids=ids, pos=pos, quat=quat), t_src=hdr.t_src)
