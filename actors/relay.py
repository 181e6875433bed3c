"""relay: re-publishes every valid message from one key on another (round trips, bridging).

Keys in: ``in_key``. Keys out: ``out_key``. The message is decoded (so validated) and re-encoded
with this actor's header; the source's ``t_src`` is kept.
"""
from __future__ import annotations

from dataclasses import dataclass

from pad import schemas as S

from .runtime import Node


@dataclass(frozen=True)
class Config:
    in_key: str = "pad/test/tick"
    out_key: str = "pad/test/echo"
    schema: str = "pad.Tick"  # schema name carried on both keys

    def __post_init__(self):
        S.latest(self.schema)  # raises on an unknown schema name


async def run(node: Node, cfg: Config) -> None:
    schema = S.latest(cfg.schema)
    pub = node.publisher(cfg.out_key, schema)
    node.subscribe(cfg.in_key, schema)
    await node.ready()
    async for _key, hdr, msg in node.messages():
        pub.put(msg, t_src=hdr.t_src)
