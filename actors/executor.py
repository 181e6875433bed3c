"""executor: the simulated Baxter executes skill-script steps as they come (ch. 6).

Keys in ``pad/script/step`` (each compiled Σ_i, in order) and ``pad/control/estop``; keys out
``pad/robot/progress`` (every repetition, each step done or failed with the reason) and
``pad/robot/state`` (the arm after each path). A thin shell over :mod:`pad.execution` and
:mod:`pad.core.execution`: it learns the basic actions from scaffolding demonstrations, lays the
table out (seeded), calibrates the Xtion against the base, then runs each step. A failed step
stops the script (the later steps build on it). The emergency stop is taken on Zenoh's own
thread, so it halts the arm before its next IK point even while a step runs.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from pad import schemas as S

from .runtime import Node


@dataclass(frozen=True)
class Config:
    seed: int = 0       # the table's layout, the tracker's noise, the calibration's poses
    demos: int = 8      # scaffolding demonstrations per basic action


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

        async for key, hdr, msg in node.messages():
            if isinstance(msg, S.EmergencyStop):
                continue   # already acted on
            try:
                st = parse_step(msg.step_json, f"{key} step {msg.index}")
            except ScriptError as e:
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
            robot.stop_event = stop
            res = execute_step(robot, skills, st.index, st.action, st.tool or None, st.part1,
                               st.part2, st.T, bool(st.ambiguous),
                               progress=lambda r, st=st: report(st, r, "running"))
            report(st, res, "done" if res.ok else "failed")
            if not res.ok:
                failed_at = st.index
    finally:
        world.close()
