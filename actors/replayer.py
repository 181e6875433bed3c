"""replay: a recording's messages as a live source inside a graph — what ``pad replay`` does, as an
actor the launcher can wait for (``stop_when``).

Keys out: the recorded keys matching ``only`` (default ``pad/sensor/**``), their bytes unchanged,
spaced as recorded (× ``speed``; 0 = as fast as possible). With it, a graph without the simulator
— recognizers, registrar, compiler — recompiles a demonstration from its recording
(``pad/graphs/pad-recompile.toml``, ``pad demo --replay``).
"""
from __future__ import annotations

import asyncio
from dataclasses import dataclass
from pathlib import Path

from .runtime import Node


@dataclass(frozen=True)
class Config:
    file: str = ""                 # the .rrd to replay
    only: str = "pad/sensor/**"    # comma-separated key expressions to replay
    speed: float = 1.0             # × real time; 0 = as fast as possible

    def __post_init__(self):
        if not self.file:
            raise ValueError("file: the recording to replay is required")
        if self.speed < 0:
            raise ValueError(f"speed: must be ≥ 0 (0 = as fast as possible), got {self.speed}")


async def run(node: Node, cfg: Config) -> None:
    from pad.recording import read_raw
    from pad.replay import plan, run_replay

    if not Path(cfg.file).is_file():
        raise ValueError(f"replay: parameter 'file': {cfg.file}: no such file")
    p = plan(read_raw(cfg.file), only=tuple(g.strip() for g in cfg.only.split(",") if g.strip()))
    if not await node.started():
        return
    # run_replay paces with blocking sleeps: in a thread, so the heartbeat keeps going
    sent = await asyncio.to_thread(run_replay, node.session, p, speed=cfg.speed or None,
                                   should_stop=lambda: node.stopping)
    node.counters.msgs_out += sent
