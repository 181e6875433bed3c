"""Chapter 2's table lifting as three actors (with ``mocap`` in ``markers = "truth"`` mode between
them): ``lift_scene`` the simulated world and its experimenter, ``lift_learner`` the imitation
and reinforcement phases, ``lift_controller`` the reach and the lifting.

Lockstep: every Vicon frame of the scene carries a ``pad/sim/lift/phase`` with the same source
time; where it ``awaits_command`` the scene waits for the ``pad/robot/lift/command`` of that time
(``command_timeout_s``, then the hands hold and it is counted), so a run is the same however
fast the bus is. The algorithms are :mod:`pad.table_lift` and :mod:`pad.core.table_lift`.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np

from pad import schemas as S

from .runtime import Node, in_sensor_time

log = logging.getLogger("pad.actor.table_lift")
FRAME_NS = 100_000_000   # one Vicon frame, 10 fps (2.3.1)
TOUCH_MARKERS = ("touch_box_1", "touch_box_2", "touch_box_3", "touch_wrist")


# --- the scene -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class SceneConfig:
    seed: int = 0
    demos: int = 10               # reach demonstrations by the human
    wave: int = 40                # calibration configurations
    trials: int = 100             # learning trials (2.4.2: 100 iterations)
    lift_s: float = 20.0          # [s] of lifting with the learned policy
    realtime: bool = False        # pace the frames at 10 fps (else as fast as the graph answers)
    command_timeout_s: float = 20.0   # [s] waiting for the robot's command of a frame
    skill_timeout_s: float = 60.0     # [s] waiting for the learner between phases

    def __post_init__(self):
        for name, least in (("demos", 1), ("wave", 4), ("trials", 1)):   # Eq. 2.1: ≥ 4 points
            if getattr(self, name) < least:
                raise ValueError(f"{name} must be ≥ {least}, got {getattr(self, name)}")
        if self.lift_s <= 0:
            raise ValueError(f"lift_s must be > 0, got {self.lift_s}")


async def run_scene(node: Node, cfg: SceneConfig) -> None:
    from pad import table_lift as P
    from pad.sims import table_lift as SM
    from pad.sims.baxter import ARM_JOINTS

    truth = node.publisher("pad/truth/objects", S.ObjectPoses)
    phase_pub = node.publisher("pad/sim/lift/phase", S.LiftPhase)
    arm_pub = node.publisher("pad/robot/state", S.RobotState)
    node.subscribe("pad/robot/lift/command", S.LiftCommand)
    node.subscribe("pad/skill/lift/reach", S.ReachSkill)
    node.subscribe("pad/skill/lift/policy", S.LiftPolicy)
    scene, rng = SM.LiftScene(), np.random.default_rng([cfg.seed, 21])
    if not await node.started():
        return
    k, got, next_at = 0, {}, time.monotonic()
    missed = 0

    class Stopped(Exception):
        """The actor was asked to stop: leave the phases."""

    async def publish(phase: str, index: int, count: int, detail: str = "", awaits: bool = False,
                      extra=None):
        nonlocal k, next_at
        if node.stopping:
            raise Stopped
        if cfg.realtime:   # 10 fps from the last frame on (a stall is not caught up in a burst)
            await node.sleep(next_at - time.monotonic())
            next_at = max(next_at, time.monotonic()) + 0.1
        for _key, h, m in node.pending():   # keep the inbox moving between commands
            got[type(m)] = (h, m)
        t = k * FRAME_NS
        names, pos = scene.markers()
        if extra is not None:
            names, pos = names + extra[0], np.vstack([pos, extra[1]])
        phase_pub.put(S.LiftPhase(phase=phase, index=index, count=count, detail=detail,
                                  awaits_command=awaits), t_src=t)
        scene.world.select_arm("left")
        arm_pub.put(S.RobotState(joints=list(ARM_JOINTS["left"]), q=scene.world.q(),
                                 T_base_gripper=scene.world.gripper_pose()), t_src=t)
        truth.put(S.ObjectPoses(names=names, pos=pos, quat=np.tile([0.0, 0, 0, 1], (len(pos), 1))),
                  t_src=t)
        k += 1
        return t

    async def wait_for(pred, timeout_s: float):
        deadline = time.monotonic() + timeout_s
        async for _key, hdr, msg in node.messages(idle_s=0.2):
            if msg is not None:
                got[type(msg)] = (hdr, msg)
                if pred(hdr, msg):
                    return msg
            if time.monotonic() > deadline or node.stopping:
                return None
        return None

    async def command(t: int):
        nonlocal missed
        cmd = await wait_for(lambda h, m: isinstance(m, S.LiftCommand) and h.t_src == t,
                             cfg.command_timeout_s)
        if node.stopping:
            raise Stopped
        if cmd is None:
            missed += 1
            log.warning("no command for the frame at %.1f s: the hands hold", t / 1e9)
        return cmd

    try:
        # 2.3.2 calibration: the robot waves its left arm
        for i, _q in enumerate(scene.wave_arm(rng, cfg.wave)):
            await publish("calibration", i, cfg.wave)
        # 2.3.3 the size bias: the human, then the robot, touch the same point of a box
        touches = SM.touch_points(rng)
        for i, (who, box, wrist) in enumerate(touches):
            await publish("touch", i, len(touches), who,
                          extra=(list(TOUCH_MARKERS), np.vstack([box, wrist])))
        # demonstrations of the reach, the table resting somewhere new each time
        for d in range(cfg.demos):
            for _ in scene.demonstrate_reach(rng):
                await publish("demonstration", d, cfg.demos)
        scene.human_away()
        scene.place_table(SM.table_pose(rng))          # a pose no demonstration saw
        # the reach: 1 s of looking at the table, then the path, point by point; the learner fits
        # the reach when the demonstrations are over (the first look frame): wait for it
        for i in range(P.REACH_LOOK_FRAMES):
            await command(await publish("look", i, P.REACH_LOOK_FRAMES, awaits=True))
            if i == 0 and S.ReachSkill not in got and await wait_for(
                    lambda h, m: isinstance(m, S.ReachSkill), cfg.skill_timeout_s) is None:
                log.error("no reach skill came from the learner: stopping")
                return
        for i in range(P.REACH_STEPS):
            cmd = await command(await publish("reach", i, P.REACH_STEPS, awaits=True))
            if cmd is not None and cmd.mode == "targets":
                R = P.grip_rotation(cmd.approach)
                for j, arm in enumerate(("left", "right")):
                    scene.move_hand(arm, cmd.targets[j], R)
        err = {arm: float(np.linalg.norm(scene.gripper_RI(arm) - scene.handle_RI(arm)))
               for arm in ("left", "right")}
        log.info("reach done: the hands %.1f / %.1f mm from the handles", err["left"] * 1e3,
                 err["right"] * 1e3)
        await publish("grasp", 0, 1)     # the reach's end, the table still resting
        lifter = P.Lifter(scene, P.Vicon(np.random.default_rng(0)))   # grasps (its Vicon unused)
        # 2.3.4 learning by trials
        heights = P.learning_heights(np.random.default_rng([cfg.seed, 24]), cfg.trials)
        for i, h in enumerate(heights):
            lifter.reset(float(h))
            cmd = await command(await publish("learning", i, cfg.trials, "trial", awaits=True))
            lifter.step(cmd.move_m if cmd is not None and cmd.mode == "move" else 0.0, float(h))
            await publish("learning", i, cfg.trials, "result")
        if S.LiftPolicy not in got and await wait_for(lambda h, m: isinstance(m, S.LiftPolicy),
                                                      cfg.skill_timeout_s) is None:
            log.error("no lift policy came from the learner: stopping")
            return
        # lifting with the learned policy while the human lifts and lowers (Fig. 2.8)
        lifter.reset(0.0)
        heights = SM.lift_trajectory(np.random.default_rng([cfg.seed, 27]), cfg.lift_s)
        for i, h in enumerate(heights):
            cmd = await command(await publish("lifting", i, len(heights), awaits=True))
            lifter.step(cmd.move_m if cmd is not None and cmd.mode == "move" else 0.0, float(h))
        await publish("done", 0, 1)
        if missed:
            log.warning("%d frames got no command in time", missed)

    except Stopped:
        log.info("stopped at frame %d", k)

def _frame(msg: S.MocapFrame):
    return list(msg.names), np.asarray(msg.pos, float), np.asarray(msg.visible, bool)


# --- the learner ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class LearnerConfig:
    seed: int = 0
    exploration: str = "guided"   # Algorithm 1 (guided) or uniform random
    states: int = 5               # 5 (Fig. 2.4) or 11 (the finer variant, 1 cm moves)

    def __post_init__(self):
        if self.exploration not in ("guided", "random"):
            raise ValueError(f"exploration {self.exploration!r} is not guided or random")
        if self.states not in (5, 11):
            raise ValueError(f"states must be 5 or 11, got {self.states}")


async def run_learner(node: Node, cfg: LearnerConfig) -> None:
    """Keys in: ``pad/sim/lift/phase``, ``pad/robot/state`` (the joint encoders' forward
    kinematics), ``pad/sensor/mocap``. Keys out: ``pad/skill/lift/reach`` once the
    demonstrations are over, ``pad/robot/lift/command`` at each learning trial,
    ``pad/skill/lift/policy`` after the last trial."""
    from pad import table_lift as P
    from pad.core import table_lift as TL
    from pad.core.calibration import homogeneous_calibration

    for key, schema in (("pad/sim/lift/phase", S.LiftPhase), ("pad/robot/state", S.RobotState),
                        ("pad/sensor/mocap", S.MocapFrame)):
        node.subscribe(key, schema)
    reach_pub = node.publisher("pad/skill/lift/reach", S.ReachSkill)
    policy_pub = node.publisher("pad/skill/lift/policy", S.LiftPolicy)
    cmd_pub = node.publisher("pad/robot/lift/command", S.LiftCommand)
    moves = TL.HAND_MOVES_M if cfg.states == 5 else P.FINE_MOVES_M
    edges = TL.tilt_edges(moves)
    learner = TL.QLearner(len(moves), len(moves), exploration=cfg.exploration, seed=cfg.seed,
                          gamma=P.GAMMA)
    await node.ready()
    phase, fk, calib, fk_at, touches = None, {}, [], [], []
    demos: dict[int, list] = {}
    trial, skill_sent, trials = None, False, 0
    streams = {S.LiftPhase: "phase", S.RobotState: "robot", S.MocapFrame: "mocap"}
    async for _key, hdr, msg in in_sensor_time(node, streams):
        if isinstance(msg, S.LiftPhase):
            phase = msg
            continue
        if isinstance(msg, S.RobotState):   # the joint encoders' forward kinematics, by time
            fk = {hdr.t_src: msg.T_base_gripper[:3, 3].copy()}
            continue
        if phase is None:
            continue
        frame = _frame(msg)
        if phase.phase == "calibration":
            if hdr.t_src in fk:             # a Vicon frame with the encoders of the same time
                calib.append(frame)
                fk_at.append(fk[hdr.t_src])
        elif phase.phase == "touch":
            try:
                m = TL.named_markers(*frame, TOUCH_MARKERS)
                touches.append((phase.detail, m[:3], m[3]))
            except TL.BadMocapFrame:
                pass
        elif phase.phase == "demonstration":
            try:
                demos.setdefault(phase.index, []).append(P.wrist_in_table(*frame))
            except (TL.BadMocapFrame, ValueError):
                pass
        elif not skill_sent:
            skill_sent = True
            try:
                H, rms = homogeneous_calibration(*P.calibration_points(calib, fk_at))
                ok = [np.array(d) for d in demos.values() if len(d) >= 2]
                if not ok:
                    raise ValueError("no demonstration of two or more good frames")
                skill = P.learn_reach(ok, P.size_bias_from(touches), H, cfg.seed)
            except ValueError as e:   # the scene waits for the skill, then stops, saying so
                log.error("cannot learn the reach: %s", e)
                continue
            reach_pub.put(S.ReachSkill(mean_T=skill.mean_T, cov_T=skill.cov_T, bias=skill.bias,
                                       H=skill.H, calibration_rms_m=rms,
                                       demonstrations=len(ok)), t_src=hdr.t_src)
        if phase.phase != "learning":
            continue
        if phase.detail == "trial":
            try:
                tilt = P.observed_tilt(frame)
                s = TL.inclination_state(tilt, edges)
                a = learner.select(s)
                trial = (s, a, tilt)
                cmd = S.LiftCommand(mode="move", targets=np.zeros((2, 3)), approach=np.zeros(3),
                                    move_m=float(moves[a]), reason="")
            except (TL.BadMocapFrame, ValueError) as e:
                trial = None
                cmd = S.LiftCommand(mode="hold", targets=np.zeros((2, 3)), approach=np.zeros(3),
                                    move_m=0.0, reason=str(e))
            cmd_pub.put(cmd, t_src=hdr.t_src)
        elif trial is not None:
            try:
                tilt_next = P.observed_tilt(frame)
                learner.update(trial[0], trial[1], TL.lift_reward(trial[2], tilt_next),
                               TL.inclination_state(tilt_next, edges))
                trials += 1
            except (TL.BadMocapFrame, ValueError):
                pass
            trial = None
        if phase.detail == "result" and phase.index == phase.count - 1:
            policy_pub.put(S.LiftPolicy(Q=learner.Q, visits=learner.visits.astype(np.int64),
                                        policy=learner.policy().astype(np.int64),
                                        moves_m=np.array(moves), edges_m=np.array(edges),
                                        exploration=cfg.exploration, trials=trials),
                           t_src=hdr.t_src)


# --- the controller ------------------------------------------------------------------------------
@dataclass(frozen=True)
class ControllerConfig:
    look_frames: int = 10   # Vicon frames of the resting table averaged before the reach


async def run_controller(node: Node, cfg: ControllerConfig) -> None:
    """Keys in: ``pad/sim/lift/phase``, ``pad/sensor/mocap``, ``pad/skill/lift/reach``,
    ``pad/skill/lift/policy``. Keys out: ``pad/robot/lift/command`` for every frame of the reach
    and of the lifting, ``pad/robot/lift/status`` with each. A frame it cannot use (a lost or
    occluded marker, NaN) makes it hold still and say which marker and why; it never stops."""
    from pad import table_lift as P
    from pad.core import table_lift as TL

    for key, schema in (("pad/sim/lift/phase", S.LiftPhase), ("pad/sensor/mocap", S.MocapFrame),
                        ("pad/skill/lift/reach", S.ReachSkill),
                        ("pad/skill/lift/policy", S.LiftPolicy)):
        node.subscribe(key, schema)
    cmd_pub = node.publisher("pad/robot/lift/command", S.LiftCommand)
    status_pub = node.publisher("pad/robot/lift/status", S.LiftStatus)
    await node.ready()
    phase, skill, policy, look, plan = None, None, None, [], None
    zeros2, zeros = np.zeros((2, 3)), np.zeros(3)

    def hold(reason: str) -> S.LiftCommand:
        return S.LiftCommand(mode="hold", targets=zeros2, approach=zeros, move_m=0.0,
                             reason=reason)

    def answer(hdr, phase, frame) -> None:
        nonlocal look, plan
        state, tilt = -1, float("nan")
        try:
            if phase.phase == "look":
                look = (look + [frame])[-cfg.look_frames:]
                cmd = hold("looking at the resting table")
            elif phase.phase == "reach":
                if plan is None:
                    if skill is None:
                        raise TL.BadMocapFrame("no reach skill from the learner")
                    plan = P.reach_plan(skill, look)
                (pl, x_RI), (pr, _) = plan["left"], plan["right"]
                i = min(phase.index, len(pl) - 1)
                cmd = S.LiftCommand(mode="targets", targets=np.stack([pl[i], pr[i]]),
                                    approach=x_RI, move_m=0.0, reason="")
            else:
                if policy is None:
                    raise TL.BadMocapFrame("no lift policy from the learner")
                corners = P.table_corners(frame)
                tilt, state = TL.table_inclination(corners), policy.state(corners)
                cmd = S.LiftCommand(mode="move", targets=zeros2, approach=zeros,
                                    move_m=policy.move(corners), reason="")
        except (TL.BadMocapFrame, ValueError) as e:   # a frame or plan it cannot use: hold
            cmd = hold(str(e))
        cmd_pub.put(cmd, t_src=hdr.t_src)
        status_pub.put(S.LiftStatus(phase=phase.phase, state=int(state), tilt_m=tilt,
                                    move_m=cmd.move_m, held=cmd.mode == "hold",
                                    reason=cmd.reason), t_src=hdr.t_src)

    def needs(phase) -> bool:
        """The frame waits for the learner's result it needs."""
        return (phase.phase == "reach" and skill is None and plan is None) or (
            phase.phase == "lifting" and policy is None)

    waiting: list = []   # frames that need the skill or the policy, answered when it comes
    async for _key, hdr, msg in in_sensor_time(node, {S.LiftPhase: "phase",
                                                      S.MocapFrame: "mocap"}):
        if isinstance(msg, (S.ReachSkill, S.LiftPolicy)):
            try:
                if isinstance(msg, S.ReachSkill):
                    if len(msg.mean_T) < 2 or msg.cov_T.shape != (len(msg.mean_T), 3, 3):
                        raise ValueError(f"mean_T {msg.mean_T.shape} and cov_T "
                                         f"{msg.cov_T.shape} must be (T ≥ 2, 3) and (T, 3, 3)")
                    skill = P.ReachSkill(msg.mean_T, msg.cov_T, msg.bias, msg.H)
                else:
                    policy = TL.TabularLiftPolicy(msg.policy, tuple(msg.moves_m),
                                                  tuple(msg.edges_m))
            except ValueError as e:
                node.reject(S.SchemaError(str(e), key=_key, schema=msg.SCHEMA))
                continue
            still = []      # answer, in order, the frames that waited for this
            for item in waiting:
                if still or needs(item[1]):
                    still.append(item)
                else:
                    answer(*item)
            waiting = still
            continue
        if isinstance(msg, S.LiftPhase):
            phase = msg
            continue
        if phase is None or not phase.awaits_command or phase.phase not in ("look", "reach",
                                                                              "lifting"):
            continue
        item = (hdr, phase, _frame(msg))
        if waiting or needs(phase):
            waiting.append(item)   # the learner's result is on its way: answer in order then
            continue
        answer(*item)
    for item in waiting:           # it never came: the hands hold, and the status says why
        answer(*item)
