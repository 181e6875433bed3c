"""ticker: a synthetic source of :class:`~pad.schemas.Tick` frames, for tests and benchmarks.

Keys out: ``key`` (default ``pad/test/tick``).
Waits for the graph's go, publishes ``count`` frames at ``rate_hz`` (0: as fast as the bus takes
them), then exits, or runs until stopped when ``count`` is 0.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pad import schemas as S

from .runtime import Node


@dataclass(frozen=True)
class Config:
    key: str = "pad/test/tick"
    rate_hz: float = 100.0  # [Hz]; 0 = as fast as possible
    count: int = 1000       # frames to send; 0 = until stopped
    seed: int = 0           # seed of the frame values

    def __post_init__(self):
        if self.rate_hz < 0:
            raise ValueError(f"rate_hz must be ≥ 0, got {self.rate_hz}")
        if self.count < 0:
            raise ValueError(f"count must be ≥ 0, got {self.count}")


async def run(node: Node, cfg: Config) -> None:
    pub = node.publisher(cfg.key, S.Tick)
    if not await node.started():
        return
    rng = np.random.default_rng(cfg.seed)
    period = 1.0 / cfg.rate_hz if cfg.rate_hz else 0.0
    loop_time = __import__("asyncio").get_running_loop().time
    t_next = loop_time()
    n = 0
    while not node.stopping and (cfg.count == 0 or n < cfg.count):
        pub.put(S.Tick(n=n, values=rng.standard_normal(16)))
        n += 1
        if period and pub.catching_up:   # a restart regenerating what was sent: no pause
            t_next = loop_time()
        elif period:
            t_next += period
            if not await node.sleep(t_next - loop_time()):
                break
        elif n % 256 == 0:
            await node.sleep(0)  # let the heartbeat and signals through
