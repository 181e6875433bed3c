"""Messages of the actor runtime itself: heartbeats, rejections, and the bench/test tick."""
from __future__ import annotations

from typing import Annotated

import numpy as np

from ._model import F, message


@message("pad.Status", 1)
class Status:
    """Heartbeat of one actor, published every 0.5 s (``actors.runtime.HEARTBEAT_S``) and when it
    stops."""

    state: Annotated[str, F(doc="life-cycle state; 'done': finished its work, session kept open "
                                 "until the graph stops", choices=("starting", "ready", "running",
                                                                   "done", "stopping", "stopped",
                                                                   "rebuilding"))]
    actor: Annotated[str, F(doc="registered actor kind, e.g. 'recorder'")]
    pid: Annotated[int, F(doc="OS process id", ge=0)]
    uptime_s: Annotated[float, F(unit="s", doc="time since the process started", ge=0)]
    msgs_in: Annotated[int, F(doc="messages accepted from the bus", ge=0)]
    msgs_out: Annotated[int, F(doc="messages published", ge=0)]
    rejected: Annotated[int, F(doc="messages that failed decoding (see pad/error/<actor>)", ge=0)]
    dropped: Annotated[int, F(doc="messages dropped by a full inbox under a drop policy", ge=0)]
    replaced: Annotated[int, F(doc="own puts muted because a replay stands in for the key", ge=0)]
    queue_depth: Annotated[int, F(doc="messages waiting in the inbox now", ge=0)]
    queue_capacity: Annotated[int, F(doc="inbox bound", ge=0)]
    rebuilt_s: Annotated[float, F(unit="s", doc="a restart: asking the recorder for its history → "
                                  "its recorded inputs replayed (-1: not a restart, or not yet)",
                                  ge=-1)] = -1.0
    caught_up_s: Annotated[float, F(unit="s", doc="a restart: asking for its history → every "
                                    "output its killed predecessor had published regenerated "
                                    "(-1: not a restart, or not yet)", ge=-1)] = -1.0
    blocked_s: Annotated[float, F(unit="s", doc="the longest Zenoh's thread waited for room in "
                                  "the full inbox (blocking policy); beyond the link lease, 10 s, "
                                  "the link closes", ge=0)] = 0.0


@message("pad.Rejection", 1)
class Rejection:
    """A message an actor refused, with the reason; the actor carries on."""

    key: Annotated[str, F(doc="bus key the bad message arrived on")]
    claimed_schema: Annotated[str, F(doc="schema it claimed; '' when unreadable")]
    field: Annotated[str, F(doc="field at fault; '' when the whole message is")]
    problem: Annotated[str, F(doc="what was wrong, in words")]
    count: Annotated[int, F(doc="rejections by this actor so far, this one included", ge=1)]


@message("pad.Degraded", 1)
class Degraded:
    """An actor working with less than it needs (a sensor gone silent), or whole again."""

    input: Annotated[str, F(doc="what is missing: a stream or key the actor reads")]
    problem: Annotated[str, F(doc="what is wrong and what the actor does about it, in words")]
    recovered: Annotated[bool, F(doc="True: the input is back (this ends the degradation)")]


@message("pad.Tick", 1)
class Tick:
    """A synthetic frame of about 200 bytes, for tests and the bus benchmark."""

    n: Annotated[int, F(doc="frame number, from 0", ge=0)]
    values: Annotated[np.ndarray, F(dtype="float64", shape=(16,), doc="payload values")]
