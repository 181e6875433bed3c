"""PAD's key space: the one module that spells ``pad/...`` keys.

Every key that carries data is listed in :data:`KEYS` with its schema, nominal rate and delivery
class; actors take their keys from their config (defaults from here), and ``pad schemas`` prints
this table.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

from pad import schemas as S

ROOT = "pad"
ALL = "pad/**"
ALIVE = "pad/alive/{actor}"          # liveliness token of each running actor
STARTED = "pad/control/started"      # liveliness token of the launcher once the graph is ready
FINISHED = "pad/control/finished"    # launcher token: sources done, graph idle; release held work
REPLACED = "pad/replaced/{key}"      # liveliness token: a replay stands in for data key {key}
MODELS = "pad/models/{actor}"        # liveliness token: the actor's pre-task models are learned
STATUS = "pad/status/{actor}"
STATUS_ALL = "pad/status/*"
ERROR = "pad/error/{actor}"
ERROR_ALL = "pad/error/*"
DEGRADED = "pad/degraded/{actor}"
HISTORY = "pad/history/{actor}"      # queryable of the recorder: a restarted actor's inputs (bus.history)
HISTORY_ALL = "pad/history/*"
CACHE = "pad/cache/{actor}"          # queryable of every actor: its last 30 s of lossless output
CACHE_ALL = "pad/cache/*"


@dataclass(frozen=True)
class KeySpec:
    """One data key: what travels on it, how often, and whether it may lose samples."""

    key: str
    schema: type
    rate_hz: float | None
    lossless: bool
    doc: str


KEYS: tuple[KeySpec, ...] = (
    KeySpec("pad/sensor/skeleton", S.SkeletonFrame, 20, True, "Kinect v1 skeleton of the demonstrator"),
    KeySpec("pad/sensor/glove", S.GloveFrame, 100, True, "Vicon glove finger and wrist angles"),
    KeySpec("pad/sensor/force", S.ForceFrame, 100, True, "FlexiForce fingertip forces"),
    KeySpec("pad/sensor/cloud", S.PointCloud, 1, True, "RGB-D point cloud (scene or Lazy Susan view)"),
    KeySpec("pad/sensor/markers", S.MarkerPoses, 25, True, "AR-marker poses seen by the Xtion"),
    KeySpec("pad/sensor/mocap", S.MocapFrame, 10, True, "Vicon markers of the table-lifting task"),
    KeySpec("pad/sensor/robot_markers", S.MarkerPoses, None, True, "AR-marker poses seen by the Xtion over Baxter's table (ch. 6)"),
    KeySpec("pad/recog/objects", S.ObjectDetections, 1, True, "objects recognized in a scene cloud"),
    KeySpec("pad/recog/low", S.ActionLikelihoods, 20, True, "low level: action HMM scores per window"),
    KeySpec("pad/recog/mid", S.ActionPosterior, 20, True, "mid level: Bayesian posterior with part and tool"),
    KeySpec("pad/recog/step", S.RecognizedStep, None, True, "a recognized step, when it has finished"),
    KeySpec("pad/sensor/templates", S.PointCloud, None, True, "Lazy Susan template views for object recognition"),
    KeySpec("pad/sensor/model", S.ModelCloud, None, True, "3D models from the Lazy Susan: parts, assemblies"),
    KeySpec("pad/control/scan", S.ScanRequest, None, True, "registrar: scan the assembled part now"),
    KeySpec("pad/recog/state", S.AssemblyStateEstimate, None, True, "the assembly state after each step"),
    KeySpec("pad/script/step", S.ScriptStep, None, True, "each compiled skill-script step"),
    KeySpec("pad/robot/progress", S.ExecutionProgress, None, True, "the executor: each repetition, step done or failed"),
    KeySpec("pad/robot/state", S.RobotState, None, True, "the executor: the arm after each path"),
    KeySpec("pad/control/estop", S.EmergencyStop, None, True, "emergency stop: the robot halts at once"),
    KeySpec("pad/sim/lift/phase", S.LiftPhase, 10, True, "table lifting: the scene's phase at each Vicon frame"),
    KeySpec("pad/robot/lift/command", S.LiftCommand, 10, True, "table lifting: the robot's hands for one frame"),
    KeySpec("pad/robot/lift/status", S.LiftStatus, 10, True, "table lifting: the controller at each frame"),
    KeySpec("pad/skill/lift/reach", S.ReachSkill, None, True, "table lifting: the learned reach (GMR, bias, calibration)"),
    KeySpec("pad/skill/lift/policy", S.LiftPolicy, None, True, "table lifting: the learned Q-table and policy"),
    KeySpec("pad/truth/body", S.BodyState, 100, True, "ground truth: the demonstrator's body"),
    KeySpec("pad/truth/segment", S.ActionSegment, None, True, "ground truth: each action performed"),
    KeySpec("pad/truth/objects", S.ObjectPoses, 25, True, "ground truth: object poses"),
    KeySpec("pad/truth/robot/objects", S.ObjectPoses, None, True, "ground truth: the robot world's objects and gripper (base frame), when the executor looks"),
    KeySpec("pad/test/tick", S.Tick, None, True, "synthetic frames for tests and benchmarks"),
    KeySpec("pad/test/echo", S.Tick, None, True, "the relay's copy of pad/test/tick (round trips, restarts)"),
    # 2 Hz: actors.runtime.HEARTBEAT_S = 0.5 s
    KeySpec(STATUS, S.Status, 2, False, "heartbeat of each actor ({actor} = instance name)"),
    KeySpec(ERROR, S.Rejection, None, True, "messages an actor rejected, with the reason"),
    KeySpec(DEGRADED, S.Degraded, None, True, "an actor carrying on without an input (a silent sensor), and its recovery"),
)

_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")


#: the data keys whose publishers lose nothing (blocking congestion control): a gap in one
#: source's sequence numbers there is a loss, which a subscriber recovers from the recorder
LOSSLESS = frozenset(s.key for s in KEYS if s.lossless and "{" not in s.key)
#: each fixed data key → the schema it carries
SCHEMA_OF = {s.key: s.schema for s in KEYS if "{" not in s.key}


#: each per-actor key as a pattern (``pad/status/*``) → the schema it carries
_PER_ACTOR = tuple((re.sub(r"\{[^}]+\}", "*", s.key), s.schema) for s in KEYS if "{" in s.key)


def schema_of(key: str) -> type | None:
    """The schema a data key carries — a fixed key of :data:`KEYS` or one of its per-actor
    keys (``pad/status/objects``); None for a key PAD does not define."""
    if key in SCHEMA_OF:
        return SCHEMA_OF[key]
    return next((schema for pattern, schema in _PER_ACTOR if glob_match(key, pattern)), None)


def check_actor_name(name: str) -> str:
    """An actor instance name is one key chunk: letters, digits, ``_ . -``."""
    if not _NAME.match(name):
        raise ValueError(f"actor name {name!r} must be letters, digits, '_', '.', '-' "
                         "(it becomes one key chunk)")
    return name


def glob_match(key: str, pattern: str) -> bool:
    """Zenoh-style key glob: ``*`` one chunk, ``**`` any number of chunks (``pad/sensor/**``)."""
    rx = "^" + "/".join(
        ".*" if chunk == "**" else re.escape(chunk).replace(r"\*", "[^/]*")
        for chunk in pattern.split("/")) + "$"
    return re.match(rx.replace("/.*", "(/.*)?").replace("^.*/", "^(.*/)?"), key) is not None
