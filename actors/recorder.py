"""recorder: writes everything on the bus to one ``.rrd`` (raw payloads + visuals).

Keys in: ``key`` (default ``pad/**``), raw. Out: the file ``out``.
Flushes every ``flush_s`` seconds (≤ 0.5 s) and on stop; see :mod:`pad.recording`.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

from pad.recording import RrdWriter

from .runtime import Node


@dataclass(frozen=True)
class Config:
    out: str = "pad-out/recording.rrd"
    key: str = "pad/**"
    flush_s: float = 0.25   # [s] flush interval
    recording_id: str = ""  # Rerun recording id ("" = random)

    def __post_init__(self):
        if not 0 < self.flush_s <= 0.5:
            raise ValueError(f"flush_s must be in (0, 0.5] s, got {self.flush_s}")


async def run(node: Node, cfg: Config) -> None:
    writer = RrdWriter(cfg.out, cfg.recording_id or None)
    node.subscribe(cfg.key, raw=True)
    await node.ready()
    next_flush = time.monotonic() + cfg.flush_s
    try:
        async for key, _hdr, payload in node.messages(idle_s=cfg.flush_s):
            if key is not None:
                writer.add(key, payload, node.last_arrival_ns)
            if time.monotonic() >= next_flush:
                writer.flush()
                next_flush = time.monotonic() + cfg.flush_s
    finally:
        writer.close()
