"""Simulated Kinect, glove, FlexiForce, AR-marker and RGB-D actors: each observes the truth as its
device.

Keys in: ``pad/truth/body`` (and ``pad/truth/objects`` for the markers). Keys out:
``pad/sensor/skeleton`` (20 Hz), ``pad/sensor/glove`` and ``pad/sensor/force`` (100 Hz),
``pad/sensor/markers`` (25 Hz), ``pad/sensor/mocap`` (10 Hz), ``pad/sensor/cloud`` (scene mode: ``rgbd_rate_hz``; template mode:
every catalog object's Lazy Susan views, then done). Each is seeded (``seed`` plus the device's name), so the same truth
gives the same readings; the noise models are in :mod:`pad.sims.sensors`. A live device replaces
one of these by publishing the same schema on the same key.
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from pad import schemas as S
from pad.sims import catalog
from pad.sims import markers as MK
from pad.sims import sensors as M

from .faults import FaultyPublisher, SensorFaults
from .runtime import Node, in_sensor_time

#: the simulator's two truth streams, taken in sensor-time order; at equal times the body first
#: (the hand is placed, then the objects' frame is observed)
TRUTH_STREAMS = {S.BodyState: "body", S.ObjectPoses: "objects"}


@dataclass(frozen=True)
class Config:
    seed: int = 0
    truth_key: str = "pad/truth/body"
    out_key: str = ""          # "" = the device's documented key
    rgbd_mode: str = "scene"   # rgbd: scene | template
    rgbd_rate_hz: float = 1.0  # [Hz] rgbd scene mode, on the sensor clock
    width: int = 320           # [px] rgbd image
    height: int = 240          # [px]
    distractors: int = 2       # rgbd scene mode: look-alike red blocks beside the red board
    scene_center_y: float = 0.0  # [m] rgbd scene mode: the camera looks at this side of the table
    objects: str = ""          # rgbd template mode: comma-separated catalog names ("" = all parts/tools)
    mocap_markers: str = "assembly"  # mocap: assembly (wrists, table corners) | truth (every object of pad/truth/objects)
    markers_camera: str = "assembly"  # markers: assembly (the demonstration's Xtion) | robot (the Xtion over Baxter's table, ch. 6)
    faults: str = ""           # injected sensor faults, e.g. "drop=0.2,nan=0.02,silent_after=20" (actors.faults)

    def __post_init__(self):
        if self.rgbd_mode not in ("scene", "template"):
            raise ValueError(f"rgbd_mode {self.rgbd_mode!r} is not scene or template")
        if self.markers_camera not in ("assembly", "robot"):
            raise ValueError(f"markers_camera {self.markers_camera!r} is not assembly or robot")
        if self.mocap_markers not in ("assembly", "truth"):
            raise ValueError(f"mocap_markers {self.mocap_markers!r} is not assembly or truth")
        if self.rgbd_rate_hz <= 0:
            raise ValueError(f"rgbd_rate_hz must be > 0, got {self.rgbd_rate_hz}")
        for name in filter(None, self.objects.split(",")):
            catalog.get(name.strip())
        SensorFaults.parse(self.faults)


class _Every:
    """Passes one frame per ``1 / rate_hz`` of sensor time: a slower device sampling the truth."""

    def __init__(self, rate_hz: float):
        self.period, self.next_t = int(1e9 / rate_hz), None

    def due(self, t_src: int) -> bool:
        if self.next_t is not None and t_src < self.next_t:
            return False
        self.next_t = (t_src // self.period + 1) * self.period
        return True


def _rng(seed: int, device: str) -> np.random.Generator:
    return np.random.default_rng([seed, zlib.crc32(device.encode())])


def _publisher(node: Node, cfg: Config, key: str, schema: type, device: str):
    """The device's publisher; with ``faults``, one that injects them (its own seeded stream)."""
    pub = node.publisher(cfg.out_key or key, schema)
    faults = SensorFaults.parse(cfg.faults)
    return FaultyPublisher(pub, faults, _rng(cfg.seed, device + "/faults")) if faults.any else pub


async def run_kinect(node: Node, cfg: Config) -> None:
    model, T_wc = M.KinectModel(), M.camera_pose()
    rng = _rng(cfg.seed, "kinect")
    pub = _publisher(node, cfg, "pad/sensor/skeleton", S.SkeletonFrame, "kinect")
    node.subscribe(cfg.truth_key, S.BodyState)
    await node.ready()
    every, last = _Every(model.rate_hz), None
    async for _k, hdr, body in node.messages():
        if not every.due(hdr.t_src):
            continue
        joints, tracked, angles = model.observe(body.joints, T_wc, rng, last)
        last = joints
        pub.put(S.SkeletonFrame(joints=joints, tracked=tracked, arm_angles=angles), t_src=hdr.t_src)


async def _each_body(node: Node, cfg: Config, out_key: str, schema: type, observe,
                     device: str) -> None:
    """The shell of a sensor that turns every truth frame into one reading."""
    pub = _publisher(node, cfg, out_key, schema, device)
    node.subscribe(cfg.truth_key, S.BodyState)
    await node.ready()
    async for _k, hdr, body in node.messages():
        pub.put(observe(body), t_src=hdr.t_src)


async def run_glove(node: Node, cfg: Config) -> None:
    model, rng = M.GloveModel(), _rng(cfg.seed, "glove")

    def observe(body: S.BodyState) -> S.GloveFrame:
        q = body.q_right if body.side == 1 else body.q_left
        return S.GloveFrame(angles=model.observe(body.fingers, q, rng))

    await _each_body(node, cfg, "pad/sensor/glove", S.GloveFrame, observe, "glove")


async def run_force(node: Node, cfg: Config) -> None:
    model, rng = M.ForceModel(), _rng(cfg.seed, "force")

    def observe(body: S.BodyState) -> S.ForceFrame:
        force, valid = model.observe(body.force, rng)
        return S.ForceFrame(force=force, valid=valid)

    await _each_body(node, cfg, "pad/sensor/force", S.ForceFrame, observe, "force")


async def run_markers(node: Node, cfg: Config) -> None:
    if cfg.markers_camera == "robot":
        return await _robot_markers(node, cfg)
    model, T_wc, rng = MK.MarkerModel(), MK.xtion_pose(), _rng(cfg.seed, "markers")
    pub = _publisher(node, cfg, "pad/sensor/markers", S.MarkerPoses, "markers")
    node.subscribe(cfg.truth_key, S.BodyState)
    node.subscribe("pad/truth/objects", S.ObjectPoses)
    await node.ready()
    hands, layout, names = np.zeros((0, 3)), None, None
    async for key, hdr, msg in in_sensor_time(node, TRUTH_STREAMS):
        if isinstance(msg, S.BodyState):
            hands = msg.joints[[7, 11]]     # Kinect hand joints: left, right
            continue
        if layout is None or msg.names != names:
            names, layout = msg.names, MK.marker_layout(tuple(msg.names))
        ids, pos, quat = model.observe(layout, msg.names, msg.pos, msg.quat, hands, T_wc, rng)
        pub.put(S.MarkerPoses(ids=ids, pos=pos, quat=quat), t_src=hdr.t_src)


ROBOT_HAND = "gripper"   # the robot world's truth names the gripper so: an occluder, not a part


async def _robot_markers(node: Node, cfg: Config) -> None:
    """``markers_camera = "robot"``: the Xtion over Baxter's table (ch. 6) — keys in
    ``pad/truth/robot/objects`` (the robot world's objects and its gripper, base frame), out
    ``pad/sensor/robot_markers`` (camera frame), one reading per truth frame."""
    from pad.execution import OBJECTS, xtion_in_base

    model, T_bx, rng = MK.MarkerModel(), xtion_in_base(), _rng(cfg.seed, "robot markers")
    pub = node.publisher(cfg.out_key or "pad/sensor/robot_markers", S.MarkerPoses)
    node.subscribe("pad/truth/robot/objects", S.ObjectPoses)
    layout = MK.marker_layout(OBJECTS)   # the markers stuck on the robot's objects: fixed ids
    await node.ready()
    async for key, hdr, msg in node.messages():
        if len(msg.names) != len(msg.pos) or len(msg.quat) != len(msg.pos):
            node.reject(S.SchemaError(f"{len(msg.names)} names for {len(msg.pos)} positions "
                                      f"and {len(msg.quat)} orientations", key=key,
                                      schema=msg.SCHEMA, field="names"))
            continue
        keep = [i for i, n in enumerate(msg.names) if n != ROBOT_HAND]
        objs = [msg.names[i] for i in keep]
        hands = msg.pos[[i for i, n in enumerate(msg.names) if n == ROBOT_HAND]]
        ids, pos, quat = model.observe(layout, objs, msg.pos[keep], msg.quat[keep], hands, T_bx,
                                       rng)
        pub.put(S.MarkerPoses(ids=ids, pos=pos, quat=quat), t_src=hdr.t_src)


async def run_rgbd(node: Node, cfg: Config) -> None:
    from pad.sims import rgbd

    cam, rng = rgbd.RGBDCamera(cfg.width, cfg.height), _rng(cfg.seed, "rgbd")
    pub = node.publisher(cfg.out_key or "pad/sensor/cloud", S.PointCloud)
    try:
        if cfg.rgbd_mode == "template":
            await _templates(node, cfg, cam, pub, rng)
        else:
            await _scene(node, cfg, cam, pub, rng)
    finally:
        cam.close()


async def _templates(node, cfg, cam, pub, rng) -> None:
    from pad.sims import rgbd

    names = [n.strip() for n in cfg.objects.split(",") if n.strip()] or [
        o.name for o in catalog.CATALOG.values() if o.kind in ("part", "tool")]
    T = rgbd.lazy_susan_camera()
    if not await node.started():
        return
    for name in names:
        cam.add_object(name)
        n = rgbd.template_views(name)
        for k in range(n):
            quat = [0, 0, np.sin(np.pi * k / n), np.cos(np.pi * k / n)]   # turned 2πk/n about z
            cam.place(name, rgbd.LAZY_SUSAN, quat)
            xyz, rgb = cam.capture(T, rng)
            pub.put(S.PointCloud(xyz=xyz, rgb=rgb, T_world_camera=T, mode="template", view=k,
                                 label=name))
            if not await node.sleep(0):   # stopped: no more views (each is a render)
                return
        cam.hide(name)


async def _scene(node, cfg, cam, pub, rng) -> None:
    from pad.sims import rgbd

    T = rgbd.scene_camera(cfg.scene_center_y)
    node.subscribe(cfg.truth_key, S.BodyState)
    node.subscribe("pad/truth/objects", S.ObjectPoses)
    await node.ready()
    every, known = _Every(cfg.rgbd_rate_hz), set()
    async for _key, hdr, msg in in_sensor_time(node, TRUTH_STREAMS):
        if isinstance(msg, S.BodyState):
            cam.place_hand(msg.joints[7] if msg.side == -1 else msg.joints[11])
            continue
        for name, p, q in zip(msg.names, msg.pos, msg.quat):
            if name not in known:
                cam.add_object(name)
                known.add(name)
                if name == "red board":   # look-alike red blocks: clutter for the recognizer
                    others = [(o, x) for o, x in zip(msg.names, msg.pos) if o in catalog.CATALOG]
                    for j, at in enumerate(rgbd.clear_places(name, p, others, cfg.distractors)):
                        cam.add_object("red board", f"distractor{j}")
                        cam.place(f"distractor{j}", at)
            cam.place(name, p, q)
        if not every.due(hdr.t_src):
            continue
        xyz, rgb = cam.capture(T, rng)
        pub.put(S.PointCloud(xyz=xyz, rgb=rgb, T_world_camera=T, mode="scene", view=0),
                t_src=hdr.t_src)


MOCAP_MARKERS = ("human_wrist_left", "human_wrist_right", "table_corner_1", "table_corner_2",
                 "table_corner_3", "table_corner_4")


async def run_mocap(node: Node, cfg: Config) -> None:
    """Vicon markers of the scene at 10 fps: the demonstrator's wrists, the table's corners, and
    every object of ``pad/truth/objects`` whose name starts with ``robot`` (the table-lifting
    scene publishes the robot's wrist and torso there)."""
    from pad.sims.scenario import TABLE_CORNERS

    model, rng = M.MocapModel(), _rng(cfg.seed, "mocap")
    pub = node.publisher(cfg.out_key or "pad/sensor/mocap", S.MocapFrame)
    if cfg.mocap_markers == "truth":
        return await _mocap_of_objects(node, model, rng, pub)
    node.subscribe(cfg.truth_key, S.BodyState)
    node.subscribe("pad/truth/objects", S.ObjectPoses)
    await node.ready()
    every, last, robot = _Every(model.rate_hz), None, ([], np.zeros((0, 3)))
    # here the objects first: the robot's markers at t, then the body frame at t is observed
    async for _k, hdr, msg in in_sensor_time(node, {S.ObjectPoses: "objects",
                                                    S.BodyState: "body"}):
        if isinstance(msg, S.ObjectPoses):
            keep = [i for i, n in enumerate(msg.names) if n.startswith("robot")]
            robot = ([msg.names[i] for i in keep], msg.pos[keep])
            continue
        if not every.due(hdr.t_src):
            continue
        names = list(MOCAP_MARKERS) + robot[0]
        points = np.vstack([msg.joints[[6, 10]], TABLE_CORNERS, robot[1]])   # Kinect wrists
        if last is not None and len(last) != len(points):
            last = None   # the marker set changed
        pos, visible = model.observe(points, rng, last)
        last = pos
        pub.put(S.MocapFrame(names=names, pos=pos, visible=visible), t_src=hdr.t_src)


async def _mocap_of_objects(node: Node, model, rng, pub) -> None:
    """``mocap_markers = "truth"``: every object of ``pad/truth/objects`` is a marker (the
    table-lifting scene publishes its markers there, ch. 2)."""
    node.subscribe("pad/truth/objects", S.ObjectPoses)
    await node.ready()
    every, last = _Every(model.rate_hz), None
    async for _k, hdr, msg in node.messages():
        if not every.due(hdr.t_src):
            continue
        if last is not None and len(last) != len(msg.pos):
            last = None   # the marker set changed
        pos, visible = model.observe(msg.pos, rng, last)
        last = pos
        pub.put(S.MocapFrame(names=list(msg.names), pos=pos, visible=visible), t_src=hdr.t_src)
