"""Graph files: which actors a graph runs, with which parameters, and how to restart them.

A graph file is TOML, the one place where the wiring lives (like dora's ``dataflow.yml``)::

    [graph]
    name = "bus-check"
    endpoint = "tcp/127.0.0.1:7447"   # rendezvous the launcher hosts (default: $PAD_ENDPOINT or this)
    stop_when = ["ticker"]            # the graph ends once these actors have exited cleanly
    drain_s = 1.0                     # [s] then wait this long before stopping the rest
    finish_ignores = []               # actors whose activity does not hold back "finished"
    unresponsive_s = 5.0              # [s] a stopped actor this long without a heartbeat is reported

    [actors.ticker]                   # instance name (one key chunk)
    kind = "ticker"                   # actor kind (default: the instance name)
    restart = "on-failure"            # never | on-failure | always
    max_restarts = 5
    backoff_s = 0.2                   # [s] first restart delay, doubled each time, capped at 5 s
    remote = false                    # true: started by hand on another host (`pad actor KIND
    #                                   --mode client --connect tcp/LAUNCHER_HOST:PORT`); waited
    #                                   for, never spawned, restarted or stopped by the launcher
    params = { rate_hz = 1000, count = 10000 }
"""
from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pad import actors
from pad.bus import keys

RESTART_POLICIES = ("never", "on-failure", "always")


class GraphError(ValueError):
    """A graph file that cannot be used; the text names file, line and key."""


@dataclass(frozen=True)
class ActorSpec:
    name: str
    kind: str
    params: dict[str, Any]
    restart: str = "on-failure"
    max_restarts: int = 5
    backoff_s: float = 0.2
    remote: bool = False   # started by hand on another host; the launcher waits for it, no more


@dataclass(frozen=True)
class Graph:
    name: str
    actors: tuple[ActorSpec, ...]
    endpoint: str | None = None
    stop_when: tuple[str, ...] = ()
    drain_s: float = 1.0
    source: str = "<graph>"
    extra: dict[str, Any] = field(default_factory=dict)
    #: actors whose work does not hold back ``pad/control/finished`` — they act on the results
    #: (a robot executing the script as it comes) or record them — so a long execution does not
    #: make the launcher release held-back perception work before it is done
    finish_ignores: tuple[str, ...] = ()
    #: [s] a stopped (SIGSTOP) actor without a heartbeat this long is reported unresponsive
    #: (heartbeats come every 0.5 s); a running one only after the launcher's BLOCKED_S
    unresponsive_s: float = 5.0


def _line_of(text: str, table: str, key: str | None = None) -> int:
    lines = text.splitlines()
    start = 0
    pat = re.compile(r"^\s*\[\s*" + r"\s*\.\s*".join(map(re.escape, table.split("."))) + r"\s*\]")
    for i, ln in enumerate(lines):
        if pat.match(ln):
            start = i
            break
    if key:
        for i in range(start, len(lines)):
            if re.match(r"^\s*" + re.escape(key) + r"\s*=", lines[i]) or re.search(
                    r"[{,]\s*" + re.escape(key) + r"\s*=", lines[i]):
                return i + 1
    return start + 1


def parse_graph(text: str, source: str = "<graph>") -> Graph:
    """Parse and validate graph TOML; every actor's parameters are checked against its Config."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise GraphError(f"{source}: {e}") from None

    def err(table: str, key: str | None, problem: str) -> GraphError:
        where = f"{table}.{key}" if key else table
        return GraphError(f"{source}:{_line_of(text, table, key)}: [{where}] {problem}")

    unknown = sorted(set(doc) - {"graph", "actors"})
    if unknown:
        raise err(unknown[0], None, "unknown table (expected [graph] and [actors.NAME])")
    g = doc.get("graph", {})
    if not isinstance(g, dict):
        raise err("graph", None, "must be a table")
    known_g = {"name", "endpoint", "stop_when", "drain_s", "finish_ignores", "unresponsive_s"}
    for k in g:
        if k not in known_g:
            raise err("graph", k, f"unknown key (known: {', '.join(sorted(known_g))})")
    specs = []
    tables = doc.get("actors", {})
    if not isinstance(tables, dict) or not tables:
        raise err("actors", None, "the graph lists no actors")
    for name, t in tables.items():
        table = f"actors.{name}"
        try:
            keys.check_actor_name(name)
        except ValueError as e:
            raise err(table, None, str(e)) from None
        if not isinstance(t, dict):
            raise err(table, None, "must be a table")
        allowed = {"kind", "params", "restart", "max_restarts", "backoff_s", "remote"}
        for k in t:
            if k not in allowed:
                raise err(table, k, f"unknown key (known: {', '.join(sorted(allowed))})")
        kind = t.get("kind", name)
        restart = t.get("restart", "on-failure")
        if restart not in RESTART_POLICIES:
            raise err(table, "restart", f"{restart!r} is not one of {', '.join(RESTART_POLICIES)}")
        max_restarts = t.get("max_restarts", 5)
        if type(max_restarts) is not int or max_restarts < 0:
            raise err(table, "max_restarts", f"must be an integer ≥ 0, got {max_restarts!r}")
        backoff = t.get("backoff_s", 0.2)
        if type(backoff) not in (int, float) or not backoff >= 0 or not math.isfinite(backoff):
            raise err(table, "backoff_s", f"must be a number ≥ 0, got {backoff!r}")
        params = t.get("params", {})
        if not isinstance(params, dict):
            raise err(table, "params", "must be a table of parameters")
        try:
            actors.make_config(kind, params)
        except actors.ActorError as e:
            bad = re.search(r"parameter '([^']+)'", str(e))
            raise err(table, bad.group(1) if bad else ("kind" if "unknown actor" in str(e) else None),
                      str(e)) from None
        remote = t.get("remote", False)
        if type(remote) is not bool:
            raise err(table, "remote", f"must be true or false, got {remote!r}")
        specs.append(ActorSpec(name, kind, params, restart, max_restarts, float(backoff), remote))
    stop_when = g.get("stop_when", [])
    if not isinstance(stop_when, list) or not all(isinstance(n, str) for n in stop_when):
        raise err("graph", "stop_when", f"must be a list of actor names, got {stop_when!r}")
    stop_when = tuple(stop_when)
    names = {s.name for s in specs}
    for n in stop_when:
        if n not in names:
            raise err("graph", "stop_when", f"names {n!r}, which is not an actor of this graph")
    ignores = g.get("finish_ignores", [])
    if not isinstance(ignores, list) or not all(isinstance(n, str) for n in ignores):
        raise err("graph", "finish_ignores", f"must be a list of actor names, got {ignores!r}")
    for n in ignores:
        if n not in names:
            raise err("graph", "finish_ignores",
                      f"names {n!r}, which is not an actor of this graph")
    drain = g.get("drain_s", 1.0)
    if type(drain) not in (int, float) or not drain >= 0 or not math.isfinite(drain):
        raise err("graph", "drain_s", f"must be a number ≥ 0, got {drain!r}")
    unresp = g.get("unresponsive_s", 5.0)
    if type(unresp) not in (int, float) or not unresp > 0 or not math.isfinite(unresp):
        raise err("graph", "unresponsive_s", f"must be a number > 0, got {unresp!r}")
    for k in ("name", "endpoint"):
        if k in g and not isinstance(g[k], str):
            raise err("graph", k, f"must be a string, got {g[k]!r}")
    return Graph(g.get("name", Path(source).stem), tuple(specs), g.get("endpoint"), stop_when,
                 float(drain), source, finish_ignores=tuple(ignores),
                 unresponsive_s=float(unresp))


def load_graph(path: str | Path) -> Graph:
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise GraphError(f"{path}: cannot read ({e.strerror})") from None
    except UnicodeDecodeError:
        raise GraphError(f"{path}: not a text (TOML) file") from None
    return parse_graph(text, str(path))
