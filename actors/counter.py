"""counter: counts what arrives on a key and checks each publisher's sequence for gaps.

Keys in: ``key`` (a key expression). On stop it writes a JSON report to ``out`` (if set):
per key and source, messages received, sequence gaps, out-of-order arrivals, first/last seq.
It is the graph's witness that nothing published after launch was lost.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from .runtime import Node


@dataclass(frozen=True)
class Config:
    key: str = "pad/test/**"
    out: str = ""   # path of the JSON report written on stop; "" = none


async def run(node: Node, cfg: Config) -> None:
    node.subscribe(cfg.key)
    await node.ready()
    stats: dict[str, dict] = {}
    async for key, hdr, _msg in node.messages():
        s = stats.setdefault(f"{key} {hdr.src}", {"received": 0, "first_seq": hdr.seq,
                                                  "last_seq": hdr.seq - 1, "gaps": 0,
                                                  "out_of_order": 0})
        s["received"] += 1
        if hdr.seq > s["last_seq"] + 1:
            s["gaps"] += hdr.seq - s["last_seq"] - 1
        elif hdr.seq <= s["last_seq"]:
            s["out_of_order"] += 1
        s["last_seq"] = max(s["last_seq"], hdr.seq)
    if cfg.out:
        Path(cfg.out).parent.mkdir(parents=True, exist_ok=True)
        Path(cfg.out).write_text(json.dumps({"streams": stats, "rejected": node.counters.rejected},
                                            indent=1))
