"""script: a skill-script file as a live source of ``pad/script/step`` — what the compiler would
have published — so ``pad execute FILE`` runs a script through the executor on the bus."""
from __future__ import annotations

import json
from dataclasses import dataclass

from pad import schemas as S

from .runtime import Node


@dataclass(frozen=True)
class Config:
    file: str = ""   # the pad.SkillScript JSON file

    def __post_init__(self):
        if not self.file:
            raise ValueError("file: the script to play is required")


async def run(node: Node, cfg: Config) -> None:
    from pad.core.script import read

    script = read(cfg.file)   # a ScriptError names the field; the launcher shows it
    pub = node.publisher("pad/script/step", S.ScriptStep)
    if not await node.started():
        return
    for st in script.steps:
        pub.put(S.ScriptStep(index=st.index, step_json=json.dumps(st.to_dict()),
                             ok=st.status == "ok"))
