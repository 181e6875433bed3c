"""PAD's actors. Each module holds a frozen ``Config`` dataclass and ``async def run(node, cfg)``.

:data:`ACTORS` is the one registry from actor kind to module; ``pad actor KIND`` and graph files
name actors by these kinds.
"""
from __future__ import annotations

import dataclasses
import importlib
import math
import typing
from types import SimpleNamespace
from typing import Any

ACTORS: dict[str, str] = {   # kind → "module" (run, Config) or "module:function[:ConfigClass]"
    "ticker": "pad.actors.ticker",
    "relay": "pad.actors.relay",
    "counter": "pad.actors.counter",
    "recorder": "pad.actors.recorder",
    "demonstrator": "pad.actors.demonstrator",
    "kinect": "pad.actors.sensors:run_kinect",
    "glove": "pad.actors.sensors:run_glove",
    "force": "pad.actors.sensors:run_force",
    "markers": "pad.actors.sensors:run_markers",
    "rgbd": "pad.actors.sensors:run_rgbd",
    "mocap": "pad.actors.sensors:run_mocap",
    "skeleton_file": "pad.actors.skeleton_file",
    "replay": "pad.actors.replayer",
    "actions": "pad.actors.recognizers:run_actions:ActionsConfig",
    "objects": "pad.actors.recognizers:run_objects:ObjectsConfig",
    "scanner": "pad.actors.assembly:run_scanner:ScannerConfig",
    "registrar": "pad.actors.assembly:run_registrar:RegistrarConfig",
    "compiler": "pad.actors.assembly:run_compiler:CompilerConfig",
    "executor": "pad.actors.executor",
    "script_player": "pad.actors.script_player",
    "lift_scene": "pad.actors.table_lift:run_scene:SceneConfig",
    "lift_learner": "pad.actors.table_lift:run_learner:LearnerConfig",
    "lift_controller": "pad.actors.table_lift:run_controller:ControllerConfig",
}


class ActorError(ValueError):
    """An unknown actor kind or a bad parameter; the text names which."""


def load(kind: str) -> SimpleNamespace:
    """The actor ``kind``: its ``Config`` class and ``run`` coroutine function."""
    try:
        target = ACTORS[kind]
    except KeyError:
        raise ActorError(f"unknown actor {kind!r} (known: {', '.join(sorted(ACTORS))})") from None
    module, _, rest = target.partition(":")
    fn, _, config = rest.partition(":")
    mod = importlib.import_module(module)
    return SimpleNamespace(Config=getattr(mod, config or "Config"), run=getattr(mod, fn or "run"),
                           module=mod)


def _convert(kind: str, name: str, tp: Any, value: Any) -> Any:
    out = _convert_type(kind, name, tp, value)
    if tp is float and not math.isfinite(out):   # NaN passes every range check (nan < 0 is
        raise ActorError(f"actor {kind!r}: parameter {name!r}: expected a finite number, "
                         f"got {value!r}")        # False); 0 says "none" where a limit is off
    return out


def _convert_type(kind: str, name: str, tp: Any, value: Any) -> Any:
    def bad(want: str) -> ActorError:
        return ActorError(f"actor {kind!r}: parameter {name!r}: expected {want}, got {value!r}")

    if isinstance(value, str) and tp is not str:  # from the command line: k=v
        text = value.strip()
        if tp is bool:
            if text.lower() in ("1", "true", "yes", "on"):
                return True
            if text.lower() in ("0", "false", "no", "off"):
                return False
            raise bad("true or false")
        try:
            return int(text) if tp is int else float(text) if tp is float else value
        except ValueError:
            raise bad("an integer" if tp is int else "a number") from None
    if tp is float and type(value) is int:
        return float(value)
    if tp in (int, float, str, bool) and type(value) is not tp:
        raise bad({int: "an integer", float: "a number", str: "a string", bool: "true or false"}[tp])
    return value


def make_config(kind: str, params: dict[str, Any]) -> Any:
    """Build actor ``kind``'s Config from ``params`` (strings from the CLI or typed TOML values)."""
    cls = load(kind).Config
    hints = typing.get_type_hints(cls)
    fields = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(params) - fields)
    if unknown:
        raise ActorError(f"actor {kind!r}: unknown parameter {unknown[0]!r} "
                         f"(known: {', '.join(sorted(fields))})")
    values = {k: _convert(kind, k, hints[k], v) for k, v in params.items()}
    try:
        return cls(**values)
    except (TypeError, ValueError) as e:
        raise ActorError(f"actor {kind!r}: {e}") from None


def describe(kind: str) -> list[tuple[str, str, Any, str]]:
    """(name, type, default, comment) of each parameter of actor ``kind``, for help texts."""
    cls = load(kind).Config
    hints = typing.get_type_hints(cls)
    import inspect
    src = inspect.getsource(cls)
    out = []
    lines = src.splitlines()
    for f in dataclasses.fields(cls):
        at = next((i for i, ln in enumerate(lines) if ln.strip().startswith(f"{f.name}:")), None)
        comment = ""
        if at is not None and "#" in lines[at]:
            parts = [lines[at].split("#", 1)[1].strip()]
            # a comment carried on over the next lines ("    #   ..." alone on its line)
            for ln in lines[at + 1:]:
                if not ln.strip().startswith("#"):
                    break
                parts.append(ln.strip()[1:].strip())
            comment = " ".join(p for p in parts if p)
        out.append((f.name, hints[f.name].__name__, f.default, comment))
    return out
