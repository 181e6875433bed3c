"""executor: the simulated Baxter executes skill-script steps as they come (ch. 6).

Keys in ``pad/script/step`` (each compiled Σ_i, in order), ``pad/control/estop`` and
``pad/sensor/robot_markers``; keys out ``pad/robot/progress`` (every repetition, each step done or
failed with the reason), ``pad/robot/state`` (the arm after each path) and
``pad/truth/robot/objects`` (its simulated world, observed by the robot Xtion's ``markers``
actor whenever the robot looks: parts are tracked through that actor, ``tracker = "bus"``).
A thin shell over :mod:`pad.execution` and
:mod:`pad.core.execution`: it learns the basic actions from scaffolding demonstrations, lays the
table out (seeded), calibrates the Xtion against the base, then runs each step. A failed step
stops the script (the later steps build on it). The emergency stop is taken on Zenoh's own
thread, so it halts the arm before its next IK point even while a step runs.
"""
from __future__ import annotations

import logging
import threading
from dataclasses import dataclass

import numpy as np

from pad import schemas as S

from .runtime import Node

log = logging.getLogger("pad.actor.executor")


@dataclass(frozen=True)
class Config:
    seed: int = 0       # the table's layout, the tracker's noise, the calibration's poses
    demos: int = 8      # scaffolding demonstrations per basic action
    tracker: str = "bus"   # bus: parts tracked through the robot Xtion's markers actor | internal: the marker model in this process
    tracker_timeout_s: float = 10.0   # [s] waiting for the markers actor's frames of one look

    def __post_init__(self):
        if self.tracker not in ("bus", "internal"):
            raise ValueError(f"tracker {self.tracker!r} is not bus or internal")


class BusTracker:
    """SimRobot's marker source over the bus: each look publishes the robot world's objects and
    gripper (``pad/truth/robot/objects``, base frame, one frame per tracker frame on the
    executor's own 25 Hz clock) and collects the ``markers`` actor's readings of exactly those
    frames from ``pad/sensor/robot_markers`` — taken on Zenoh's thread, since the executor's loop
    is busy with the step."""

    def __init__(self, node, timeout_s: float):
        import queue

        self.node, self.timeout_s, self.t = node, timeout_s, 0
        self.q: queue.Queue = queue.Queue()
        self.early: dict[int, S.MarkerPoses] = {}   # readings of a later look (a restart's replay)
        self.truth = node.publisher("pad/truth/robot/objects", S.ObjectPoses)
        # a restart replaying its steps gets the readings of its predecessor's looks (replay):
        # its looks then are not published again, their frames already answered
        node.on_message("pad/sensor/robot_markers",
                        lambda hdr, msg: self.q.put((hdr.t_src, msg)), S.MarkerPoses,
                        replay=True)
        # subscribed as well, so that a malformed one is rejected and counted (the loop skips
        # the valid ones: they were taken here)
        node.subscribe("pad/sensor/robot_markers", S.MarkerPoses)
        self.missing = 0
        self.cut_short = False   # a look the actor's stop cut short (its step is "stopped")

    def __call__(self, names, pos, quat, hand, n):
        import queue
        import time

        msg = S.ObjectPoses(names=list(names) + ["gripper"], pos=np.vstack([pos, hand[:1]]),
                            quat=np.vstack([quat, [[0.0, 0, 0, 1]]]))
        sent = set()
        for _ in range(n):
            self.t += 40_000_000                      # 25 Hz
            sent.add(self.t)
            self.truth.put(msg, t_src=self.t)
        got, deadline = {}, time.monotonic() + self.timeout_s
        for t in sorted(sent & self.early.keys()):
            m = self.early.pop(t)
            got[t] = (m.ids, m.pos, m.quat)
        while len(got) < n and time.monotonic() < deadline and not self.node.stopping:
            try:
                t, m = self.q.get(timeout=0.1)
            except queue.Empty:
                continue
            if t in sent:
                got[t] = (m.ids, m.pos, m.quat)
            elif t > self.t:
                self.early[t] = m
        if len(got) < n and self.node.stopping:   # (at a stop the markers actor may be gone)
            self.cut_short = True
        elif len(got) < n:
            self.missing += n - len(got)
            log.warning("robot markers: %d of %d frames came back in %.0f s (is the robot "
                        "Xtion's markers actor running?)", len(got), n, self.timeout_s)
        return [got[t] for t in sorted(got)]


async def run(node: Node, cfg: Config) -> None:
    from pad.core.execution import StepResult, execute_step
    from pad.core.script import ScriptError, parse_step
    from pad.execution import SimRobot, calibrate, layout, learn_skills, xtion_in_base
    from pad.sims.baxter import ARM_JOINTS, BaxterWorld
    from pad.sims.markers import MarkerModel

    node.subscribe("pad/script/step", S.ScriptStep)
    node.subscribe("pad/control/estop", S.EmergencyStop)
    stop = threading.Event()

    node.on_message("pad/control/estop", lambda hdr, msg: stop.set(), S.EmergencyStop)
    progress = node.publisher("pad/robot/progress", S.ExecutionProgress)
    arm = node.publisher("pad/robot/state", S.RobotState)
    skills = learn_skills(cfg.seed, cfg.demos)
    rng = np.random.default_rng([cfg.seed, 67])
    T_bx, markers = xtion_in_base(), MarkerModel()
    world = BaxterWorld(layout(rng))
    try:
        robot = SimRobot(world, skills, calibrate(world, T_bx, markers, rng), T_bx, rng, markers)
        if cfg.tracker == "bus":
            robot.marker_source = BusTracker(node, cfg.tracker_timeout_s)
        robot.on_path = lambda: arm.put(S.RobotState(
            joints=list(ARM_JOINTS[world.arm]), q=world.q(), T_base_gripper=world.gripper_pose()))
        await node.ready()
        failed_at = None

        def report(st, res: StepResult, status: str) -> None:
            progress.put(S.ExecutionProgress(
                step=st.index, action=st.action, status=status, repetition=res.repetitions,
                reason=res.reason, state_error_mm=-1.0 if res.state_error_mm is None
                else float(res.state_error_mm), state_error_deg=-1.0
                if res.state_error_deg is None else float(res.state_error_deg)))

        class Halt:   # what the robot checks at every path point: the e-stop key, or the actor
            tripped = False   # stopped (a step runs for seconds holding the loop)

            def is_set(self) -> bool:
                if stop.is_set():
                    return True
                self.tripped = self.tripped or node.stopping
                return self.tripped

        async for key, hdr, msg in node.messages(drain_on_stop=False):
            if isinstance(msg, (S.EmergencyStop, S.MarkerPoses)):
                continue   # already acted on, on Zenoh's thread
            try:
                st = parse_step(msg.step_json, f"{key} step {msg.index}")
            except (ScriptError, ValueError, TypeError, OverflowError) as e:  # never die on one
                node.reject(S.SchemaError(str(e), key=key, schema=msg.SCHEMA, field="step_json"))
                continue
            if failed_at is not None or st.T is None or stop.is_set():
                why = ("emergency stop" if stop.is_set() else
                       f"step {failed_at + 1} failed before it" if failed_at is not None else
                       f"no state in the script ({st.reason})")
                report(st, StepResult(st.index, st.action, False, why), "failed")
                failed_at = st.index if failed_at is None else failed_at
                continue
            robot.estop = False
            robot.stop_event = halt = Halt()
            tracker = robot.marker_source if cfg.tracker == "bus" else None
            if tracker is not None:
                tracker.cut_short = False
            res = execute_step(robot, skills, st.index, st.action, st.tool or None, st.part1,
                               st.part2, st.T, bool(st.ambiguous),
                               progress=lambda r, st=st: report(st, r, "running"))
            if not res.ok and (halt.tripped or tracker is not None and tracker.cut_short):
                res.reason = "stopped: the executor was stopped during the step"
            report(st, res, "done" if res.ok else "failed")
            if not res.ok:
                failed_at = st.index
    finally:
        world.close()
