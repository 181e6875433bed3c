"""Every message that crosses PAD's bus, defined once.

``decode``/``encode`` are the only way bytes become messages and back; ``registered()`` lists the
catalog for ``pad schemas`` and the README reference.
"""
from ._model import (F, FieldSpec, Header, HEADER_KEYS, Message, SchemaError, decode, encode,
                     encode_array, encode_with, encoder, header_prefix, latest, lookup, message,
                     read_header, registered)
from .runtime import Degraded, Rejection, Status, Tick
from .truth import ActionSegment, BodyState, ObjectPoses
from .recognition import (ActionLikelihoods, ActionPosterior, AssemblyStateEstimate, ModelCloud,
                          ObjectDetections, RecognizedStep, ScanRequest, ScriptStep)
from .robot import EmergencyStop, ExecutionProgress, RobotState
from .lift import LiftCommand, LiftPhase, LiftPolicy, LiftStatus, ReachSkill
from .sensors import (ARM_ANGLES, FORCE_FINGERS, GLOVE_JOINTS, KINECT_JOINTS, ForceFrame,
                      GloveFrame, MarkerPoses, MocapFrame, PointCloud, SkeletonFrame)

__all__ = [
    "F", "FieldSpec", "Header", "HEADER_KEYS", "Message", "SchemaError", "decode", "encode",
    "encode_with", "encoder", "header_prefix", "encode_array", "latest", "lookup", "message", "read_header", "registered",
    "Rejection", "Status", "Tick", "ActionSegment", "BodyState", "ObjectPoses",
    "ActionLikelihoods", "ActionPosterior", "ObjectDetections", "RecognizedStep",
    "AssemblyStateEstimate", "ModelCloud", "ScanRequest", "ScriptStep",
    "EmergencyStop", "ExecutionProgress", "RobotState",
    "LiftCommand", "LiftPhase", "LiftPolicy", "LiftStatus", "ReachSkill",
    "ARM_ANGLES", "FORCE_FINGERS", "GLOVE_JOINTS", "KINECT_JOINTS",
    "ForceFrame", "GloveFrame", "MarkerPoses", "MocapFrame", "PointCloud", "SkeletonFrame",
]
