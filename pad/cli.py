"""The ``pad`` command line. Each sub-command is a thin shell over a module of the package.

User mistakes (a bad graph file, an unknown actor or parameter, a missing or corrupt ``.rrd``)
end in one line ``pad: error: ...`` and exit code 2, never a traceback.
"""
from __future__ import annotations

import argparse
import asyncio
import dataclasses
import json
import logging
import math
import os
import signal
import sys
import time
from pathlib import Path

from pad import schemas as S

EXIT_USAGE = 2


from pad.errors import UserError, one_line  # noqa: E402  (UserError re-exported: pad.cli.UserError)


def _console():
    """A rich console that does not squeeze tables to 80 columns when piped."""
    from rich.console import Console

    c = Console()
    return c if c.is_terminal else Console(width=140)


def _print_json_last(obj: dict) -> None:
    print(json.dumps(obj, sort_keys=True, default=str))


def _bus_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint to connect to, e.g. tcp/10.0.0.2:7447 (repeatable); "
                        "default $PAD_ENDPOINT or tcp/127.0.0.1:7447")
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="endpoint to listen on (repeatable)")
    p.add_argument("--tls-ca", metavar="PEM", help="mutual TLS: the graph's CA certificate "
                                                   "(with --tls-cert, --tls-key; tls/ endpoints)")
    p.add_argument("--tls-cert", metavar="PEM", help="mutual TLS: this process's certificate")
    p.add_argument("--tls-key", metavar="PEM", help="mutual TLS: this process's private key")


def _security(args, endpoints, trusted: str = "") -> dict:
    """BusConfig extra entries from the TLS flags (all three or none) and a router's --trusted.
    ``endpoints``: the ones the process listens on or connects to; TLS files with none of them
    tls/ (or quic/) would be ignored by Zenoh, a link the user thinks secured that is not."""
    from pad.bus.security import command_acl, tls_settings

    files = (args.tls_ca, args.tls_cert, args.tls_key)
    extra: dict = {}
    if any(files):
        if not all(files):
            raise UserError("--tls-ca, --tls-cert and --tls-key go together")
        if not any(ep.startswith(("tls/", "quic/")) for ep in endpoints):
            raise UserError(f"--tls-ca/--tls-cert/--tls-key secure tls/ links only, and "
                            f"{', '.join(endpoints)} has none: give a tls/HOST:PORT endpoint")
        try:
            extra.update(tls_settings(*files))
        except ValueError as e:
            raise UserError(str(e)) from None
    if trusted:
        if not extra:
            raise UserError("--trusted names certificate CNs: it needs --tls-ca/--tls-cert/--tls-key")
        extra.update(command_acl(trusted.split(",")))
    return extra


def _session(args):
    from pad.bus import BusConfig, open_session

    bus = BusConfig.for_actor(tuple(args.connect), tuple(args.listen))
    try:   # (the commands say themselves when they reach nobody: _warn_if_alone)
        return open_session(dataclasses.replace(
            bus, extra=_security(args, bus.connect + bus.listen)), warn_after_s=None)
    except ConnectionError as e:
        raise UserError(str(e)) from None


# --- actor / up / router ------------------------------------------------------------------------

def cmd_actor(args) -> int:
    from pad import actors
    from pad.actors.runtime import serve
    from pad.bus import BusConfig

    params: dict = {}
    if args.params_json:
        try:
            given = json.loads(args.params_json)
        except json.JSONDecodeError as e:
            raise UserError(f"--params-json: not JSON ({e})") from None
        if not isinstance(given, dict):
            raise UserError(f"--params-json: expected one JSON object {{\"name\": value, ...}}, "
                            f"got {type(given).__name__}")
        params.update(given)
    for kv in args.param:
        if "=" not in kv:
            raise UserError(f"--param {kv!r}: expected KEY=VALUE")
        k, v = kv.split("=", 1)
        params[k.strip()] = v
    try:
        mod = actors.load(args.kind)
        cfg = actors.make_config(args.kind, params)
    except actors.ActorError as e:
        raise UserError(str(e)) from None
    name = args.kind if args.name is None else args.name   # (--name "" is refused below)
    try:
        from pad.bus import keys
        keys.check_actor_name(name)
    except ValueError as e:
        raise UserError(f"--name: {e}") from None
    bus = BusConfig.for_actor(tuple(args.connect), tuple(args.listen))
    if args.mode == "client":   # on another host: everything through the router it connects to
        bus = BusConfig("client", bus.connect, ())
    bus = dataclasses.replace(bus, extra=_security(args, bus.connect + bus.listen))
    try:
        return asyncio.run(serve(mod.run, cfg, name=name, kind=args.kind, bus=bus,
                                 wait_for_start=not args.no_wait,
                                 inbox_capacity=args.inbox, linger=args.linger,
                                 parent=args.parent))
    except ConnectionError as e:
        raise UserError(str(e)) from None


def cmd_up(args) -> int:
    from pad.graph import GraphError, load_graph

    try:
        graph = load_graph(args.graph)
    except GraphError as e:
        raise UserError(str(e)) from None
    from pad.bus.session import default_endpoint

    security = _security(args, (args.endpoint or graph.endpoint or default_endpoint(),),
                         args.trusted)
    tls = [a for flag, v in (("--tls-ca", args.tls_ca), ("--tls-cert", args.tls_cert),
                             ("--tls-key", args.tls_key)) if v for a in (flag, str(Path(v).resolve()))]
    summary = run_graph(graph, endpoint=args.endpoint, security=security, actor_args=tuple(tls),
                        table=not args.no_table and sys.stdout.isatty())
    if args.json:
        _print_json_last(summary)
    from pad.launcher import failed_actors

    failed = failed_actors(summary)
    return 1 if failed else 0


def run_graph(graph, *, endpoint: str | None = None, table: bool = False,
              security: dict | None = None, actor_args: tuple[str, ...] = (),
              on_launch=None) -> dict:
    """Run a graph to its end, with a live status table on a terminal; Ctrl-C stops it.
    ``security``: the launcher's own TLS/ACL settings; ``actor_args``: extra `pad actor` flags
    for every actor it starts (the same TLS files); ``on_launch(launcher)`` is called before it
    runs (fault injection: `pad demo --kill`)."""
    from pad.launcher import LaunchError, Launcher, status_table

    launcher = Launcher(graph, endpoint=endpoint, security=security, actor_args=actor_args)
    if on_launch is not None:
        on_launch(launcher)
    live = None
    if table:
        from rich.live import Live

        live = Live(status_table(launcher), refresh_per_second=4, transient=False)
        last = [0.0]

        def update(lch):
            if time.monotonic() - last[0] > 0.25:
                last[0] = time.monotonic()
                live.update(status_table(lch))

        launcher.on_update = update
    # Ctrl-C / SIGTERM stop this graph while it runs; afterwards the caller's handlers are back
    # (`pad chaos` runs two graphs and turns SIGTERM into SystemExit between them)
    before = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    for sig in before:
        signal.signal(sig, lambda *_: launcher.request_stop())
    try:
        if live:
            with live:
                summary = launcher.run()
                live.update(status_table(launcher))
        else:
            summary = launcher.run()
    except LaunchError as e:
        raise UserError(str(e)) from None
    finally:
        for sig, handler in before.items():
            signal.signal(sig, handler)
    return summary


def cmd_router(args) -> int:
    from pad.bus import BusConfig, open_session

    cfg = BusConfig.for_router(tuple(args.listen), tuple(args.connect))
    cfg = dataclasses.replace(cfg, extra=_security(args, cfg.listen + cfg.connect, args.trusted))
    try:
        session = open_session(cfg)
    except ConnectionError as e:
        raise UserError(str(e)) from None
    print(f"pad router {session.zid()} listening on {', '.join(cfg.listen)}", flush=True)
    stop = [False]
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.__setitem__(0, True))
    while not stop[0]:
        time.sleep(0.1)
    session.close()
    return 0


# --- recordings ---------------------------------------------------------------------------------

def _read_rrd(path: str):
    from pad.recording import RecordingError, read_raw

    try:
        return read_raw(path)
    except RecordingError as e:
        raise UserError(str(e)) from None


def cmd_replay(args) -> int:
    from pad.bus.session import reached
    from pad.replay import plan, run_replay

    if args.speed == "max":
        speed = None
    else:
        try:
            speed = float(args.speed)
            if not speed >= MIN_RATE or not math.isfinite(speed):
                raise ValueError
        except ValueError:
            raise UserError(f"--speed {args.speed!r}: expected a number ≥ {MIN_RATE:g} "
                            "or 'max'") from None
    rows = _read_rrd(args.file)
    p = plan(rows, tuple(args.only), tuple(args.replace))
    if not p.rows:
        raise UserError(f"{args.file}: no recorded message matches "
                        f"{' '.join(args.only + args.replace) or 'the default selection'}")
    session = _session(args)
    stop = [False]
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.__setitem__(0, True))
    t0 = time.monotonic()
    unheard: list[str] = []

    def no_subscriber(keys_: list[str]) -> None:
        unheard.extend(keys_)
        if reached(session):   # (alone, _warn_if_alone has said why)
            print(f"pad: warning: no subscriber after {args.wait_subscribers:g} s for "
                  f"{len(keys_)} of {n_keys} keys ({', '.join(keys_[:3])}"
                  f"{', …' if len(keys_) > 3 else ''}); they are sent anyway",
                  file=sys.stderr)

    n_keys = len({r.key for r in p.rows})
    try:
        _warn_if_alone(session, args)
        sent = run_replay(session, p, speed=speed, loop=args.loop,
                          wait_subscribers_s=args.wait_subscribers, should_stop=lambda: stop[0],
                          # (with no wait, no subscription would have arrived yet)
                          on_no_subscriber=no_subscriber if args.wait_subscribers > 0 else None)
    finally:
        session.close()
    # a --loop replay runs until it is stopped; one cut short did not send all it was asked to
    cut_short = stop[0] and not args.loop and sent < len(p.rows)
    result = {"file": args.file, "sent": sent, "keys": n_keys, "unheard_keys": unheard,
              "replaced": list(p.replaced), "wall_s": round(time.monotonic() - t0, 3),
              "stopped": stop[0]}
    print(f"replayed {sent} messages on {result['keys']} keys in {result['wall_s']} s"
          + (f"; stood in for {', '.join(p.replaced)}" if p.replaced else "")
          + (f"; stopped before the end ({len(p.rows) - sent} not sent)" if cut_short else ""))
    if args.json:
        _print_json_last(result)
    return 130 if cut_short else 0


def cmd_rrd_info(args) -> int:
    from rich.table import Table

    from pad.recording import summarise

    rows = _read_rrd(args.file)
    infos = summarise(rows)
    span = (rows[-1].recv_ns - rows[0].recv_ns) / 1e9 if rows else 0.0
    if not args.json:
        t = Table(title=f"{args.file}: {len(rows)} messages over {span:.2f} s")
        for col in ("key", "schema", "count", "rate (Hz)", "first (s)", "last (s)"):
            t.add_column(col, justify="left" if col in ("key", "schema") else "right")
        t0 = rows[0].recv_ns if rows else 0
        for i in infos:
            t.add_row(i.key, i.schema, str(i.count), f"{i.rate_hz:.1f}",
                      f"{(i.first_ns - t0) / 1e9:.3f}", f"{(i.last_ns - t0) / 1e9:.3f}")
        _console().print(t)
    else:
        _print_json_last({"file": args.file, "messages": len(rows), "span_s": span,
                          "keys": [i.__dict__ for i in infos]})
    return 0


# --- topics -------------------------------------------------------------------------------------

def _warn_if_alone(session, args, wait_s: float = 1.0) -> None:
    """One line on stderr when the session reached no router and no peer within ``wait_s``:
    zenoh's peer mode does not fail on an endpoint nobody listens on, so a wrong --connect or
    PAD_ENDPOINT would otherwise look like a quiet bus."""
    from pad.bus.session import default_endpoint, reached

    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        if reached(session):
            return
        time.sleep(0.05)

    where = ", ".join(args.connect) or default_endpoint()
    print(f"pad: warning: nothing reached at {where} (no router, no peer): is a graph or "
          "`pad router` running there? (--connect, PAD_ENDPOINT)", file=sys.stderr)


def cmd_topic(args) -> int:
    import threading

    session = _session(args)
    lock = threading.Lock()
    try:
        if args.topic_cmd == "list":
            seen: dict[str, list] = {}

            def on_sample(s):
                with lock:
                    e = seen.setdefault(str(s.key_expr), [0, ""])
                    e[0] += 1
                    if not e[1]:
                        try:
                            e[1] = S.read_header(s.payload.to_bytes()).schema
                        except S.SchemaError:
                            e[1] = "?"

            sub = session.declare_subscriber(args.key, on_sample)
            _warn_if_alone(session, args)
            time.sleep(args.duration)
            sub.undeclare()
            from pad.bus import keys

            replies = session.liveliness().get(keys.ALIVE.format(actor="*"), timeout=1.0)
            alive = [str(r.ok.key_expr).rsplit("/", 1)[-1] for r in replies if r.ok]
            for key, (n, schema) in sorted(seen.items()):
                print(f"{key}  {schema}  {n / args.duration:.1f} Hz")
            print(f"actors alive: {', '.join(sorted(alive)) or 'none'}")
            if args.json:
                _print_json_last({"keys": {k: {"schema": v[1], "rate_hz": v[0] / args.duration}
                                           for k, v in seen.items()}, "actors": sorted(alive)})
        elif args.topic_cmd == "echo":
            n = [0]
            done = threading.Event()

            from pad.bus import keys

            def on_sample(s):
                payload = s.payload.to_bytes()
                want = keys.schema_of(str(s.key_expr))   # the schema the key carries, if PAD's
                try:
                    hdr, msg = S.decode(payload, str(s.key_expr), (want,) if want else None)
                    text = f"{s.key_expr} {hdr.schema} v{hdr.v} src={hdr.src} seq={hdr.seq}: {msg}"
                except S.SchemaError as e:
                    text = f"{s.key_expr} REJECTED: {e}"
                with lock:
                    print(text, flush=True)
                    n[0] += 1
                    if args.count and n[0] >= args.count:
                        done.set()

            sub = session.declare_subscriber(args.key, on_sample)
            _warn_if_alone(session, args)
            done.wait(args.timeout or None)
            sub.undeclare()
        elif args.topic_cmd == "hz":
            stamps: list[float] = []
            sub = session.declare_subscriber(args.key, lambda s: stamps.append(time.monotonic()))
            _warn_if_alone(session, args)
            t_end = time.monotonic() + args.duration
            rate = 0.0
            while time.monotonic() < t_end:
                time.sleep(min(1.0, max(0.0, t_end - time.monotonic())))
                recent = [t for t in stamps if t > time.monotonic() - args.window]
                rate = (len(recent) - 1) / (recent[-1] - recent[0]) if len(recent) > 1 else 0.0
                print(f"{args.key}: {rate:.1f} Hz over the last {args.window:.0f} s "
                      f"({len(stamps)} messages)", flush=True)
            sub.undeclare()
            if args.json:
                _print_json_last({"key": args.key, "rate_hz": rate, "messages": len(stamps)})
        elif args.topic_cmd == "pub":
            from pad.bus import Publisher

            if "*" in args.key or "$" in args.key:
                raise UserError(f"pad topic pub: {args.key!r} is a pattern; publish on one key")
            try:
                cls = S.latest(args.schema)
                try:
                    fields = json.loads(args.data)
                except ValueError as e:
                    raise ValueError(f"--data is not JSON ({e})") from None
                if not isinstance(fields, dict):
                    raise ValueError(f"--data must be a JSON object of {cls.SCHEMA}'s fields, "
                                     f"got {type(fields).__name__}")
                for spec in cls.FIELDS:
                    if spec.type.__name__ == "ndarray" and spec.name in fields:
                        import numpy as np
                        raw = fields[spec.name]
                        if np.dtype(spec.meta.dtype) == np.bool_ and any(   # numpy makes any
                                not isinstance(x, (bool, int)) or x not in (0, 1)  # object True
                                for x in np.ravel(np.asarray(raw, dtype=object))):
                            raise ValueError(f"field {spec.name!r}: expected true/false (or 1/0) "
                                             f"values, got {raw!r}")
                        try:
                            fields[spec.name] = np.asarray(raw, dtype=spec.meta.dtype)
                        except (ValueError, TypeError) as e:
                            raise ValueError(f"field {spec.name!r}: {e}") from None
                msg = cls(**fields)
                # what every subscriber will check (types, ranges, finiteness), checked first
                S.decode(S.encode(msg, src=args.src, seq=0, t_src=0, t_pub=0), args.key, (cls,))
            except (ValueError, TypeError) as e:
                raise UserError(f"pad topic pub: {e}") from None
            from pad.bus import keys

            want = keys.schema_of(args.key)
            if want is not None and want is not cls:
                raise UserError(f"pad topic pub: {args.key} carries {want.SCHEMA}, not "
                                f"{cls.SCHEMA} (`pad schemas` lists each key's schema)")
            if 0 < args.rate < MIN_RATE:
                raise UserError(f"--rate {args.rate:g}: expected 0 (back to back) or ≥ "
                                f"{MIN_RATE:g} Hz")
            pub = Publisher(session, args.key, cls, args.src)
            _warn_if_alone(session, args, 0.5)
            time.sleep(0.5)  # let the subscriptions arrive
            for i in range(args.count):
                pub.put(msg)
                if args.rate:
                    time.sleep(1.0 / args.rate)
            print(f"published {args.count} × {cls.SCHEMA} on {args.key}")
    finally:
        session.close()
    return 0


# --- reference ----------------------------------------------------------------------------------

def schema_reference(markdown: bool = False) -> str:
    """The key and schema reference (``pad schemas``; the README carries the markdown form)."""
    from pad.bus import keys

    out = []
    out.append("| key | schema | rate | delivery |")
    out.append("|---|---|---|---|")
    for k in keys.KEYS:
        rate = f"{k.rate_hz:g} Hz" if k.rate_hz else "on event"
        out.append(f"| `{k.key}` | `{k.schema.SCHEMA}` v{k.schema.VERSION} | {rate} | "
                   f"{'lossless' if k.lossless else 'best effort'} |")
    out.append("")
    out.append("Every message also carries the header: `schema` (str), `v` (int), `src` (str, "
               "actor), `seq` (int, from 0 per publisher), `t_src` (int [ns], sensor clock), "
               "`t_pub` (int [ns], publish time). Arrays are maps `{dtype, shape, data}` with "
               "little-endian numpy dtype strings (`<f4`, `|b1`, ...).")
    for cls in S.registered():
        out.append("")
        out.append(f"#### `{cls.SCHEMA}` v{cls.VERSION}")
        out.append("")
        out.append(cls.DOC)
        out.append("")
        out.append("| field | type | unit | frame | meaning |")
        out.append("|---|---|---|---|---|")
        for f in cls.FIELDS:
            m = f.meta
            extra = []
            if m.choices:
                extra.append("one of " + ", ".join(f"`{c}`" for c in m.choices))
            if m.ge is not None or m.le is not None:
                extra.append(f"range [{m.ge if m.ge is not None else '-∞'}, "
                             f"{m.le if m.le is not None else '∞'}]")
            if (f.type is float or (m.dtype or "").startswith("float")) and m.finite:
                extra.append("finite")
            doc = m.doc + (f" ({'; '.join(extra)})" if extra else "")
            out.append(f"| `{f.name}` | `{f.type_text()}` | {m.unit or '–'} | {m.frame or '–'} | {doc} |")
    text = "\n".join(out)
    if markdown:
        return text
    return text.replace("`", "")


def cmd_schemas(args) -> int:
    print(schema_reference(markdown=args.markdown))
    return 0


# --- demo and bench -----------------------------------------------------------------------------

def cmd_demo(args) -> int:
    from pad.demo import run_demo

    return run_demo(args)


def _progress(total: int, label: str):
    """A rich progress bar on stderr; returns (advance(text), close())."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
    from rich.console import Console

    prog = Progress(TextColumn(label), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                    TextColumn("{task.description}"), console=Console(stderr=True))
    task = prog.add_task("", total=total)
    prog.start()
    first = [True]

    def advance(text: str) -> None:
        if not first[0]:
            prog.advance(task)
        first[0] = False
        prog.update(task, description=text)

    def close() -> None:
        prog.update(task, completed=total)
        prog.stop()

    return advance, close


def _with_progress(total: int, label: str, work):
    """``work(advance)`` under a :func:`_progress` bar, closed however it ends; its ValueError (a
    user's bad argument, said by the core) becomes a UserError."""
    advance, close = _progress(total, label)
    try:
        return work(advance)
    except ValueError as e:
        raise UserError(str(e)) from None
    finally:
        close()


def cmd_sim(args) -> int:
    import numpy as np

    from pad.core.anthropometry import subject_set
    from pad.sims.separability import GROUPS, separability

    try:
        subjects = subject_set(args.subjects)
    except ValueError as e:
        raise UserError(str(e)) from None
    if len(subjects) < 2:   # (separability says so too, but after rendering the first)
        raise UserError(f"--subjects {args.subjects}: needs a training subject and at least one "
                        "test subject")
    check_png(args.png)
    n_actions = len({a for acts, _ in GROUPS.values() for a in acts})
    res = _with_progress(n_actions * len(subjects), "rendering executions",
                         lambda advance: separability(subjects, args.train, args.test, args.seed,
                                                      progress=advance))
    from rich.table import Table

    t = Table(title=f"motion-only separability: nearest centroid, trained on subject "
                    f"{subjects[0].id}, tested on {', '.join(s.id for s in subjects[1:])}")
    for col in ("group", "channel", "accuracy", "chance", "meant to be"):
        t.add_column(col)
    for name, r in res.items():
        t.add_row(name, r["channel"], f"{r['accuracy']:.2f}", f"{r['chance']:.2f}",
                  "hard (≤ 0.75)" if r["hard"] else "easy")
    _console().print(t)
    from pad.plots import confusion_grid

    png = confusion_grid(args.png, [(name, r["actions"], np.array(r["confusion"]))
                                    for name, r in res.items()],
                         title=f"motion-only nearest centroid: trained on subject {subjects[0].id}")
    print(f"confusion matrices: {png}")
    if args.json:
        _print_json_last({"groups": res, "subjects": [s.id for s in subjects], "png": str(png),
                          "train": args.train, "test": args.test, "seed": args.seed})
    return 0


def cmd_sim_reach(args) -> int:
    from pad.core.anthropometry import subject_set
    from pad.sims.reach import reach_report
    from pad.sims.scenario import default_repeats

    try:
        subjects = subject_set(args.subjects)
    except ValueError as e:
        raise UserError(str(e)) from None
    check_scenario(args.scenario)
    repeats = args.repeats if args.repeats is not None else default_repeats(args.scenario)
    res = _with_progress(len(subjects), f"rendering {args.scenario} sessions",
                         lambda advance: reach_report(args.scenario, subjects, repeats, args.seed,
                                                      progress=advance))
    from rich.table import Table

    t = Table(title=f"{args.scenario}: the arm's worst IK miss (mm) during the action · on the "
                    "way to it (reach, grasp, carry)")
    t.add_column("action")
    for sid, r in res.items():
        t.add_column(f"subject {sid} ({r['height_cm']:.0f} cm)")

    def cell(m: dict | None) -> str:
        return "" if m is None else f"{m['action']['max_mm']:.0f} · {m['approach']['max_mm']:.0f}"

    for a in sorted({a for r in res.values() for a in r["actions"]}):
        t.add_row(a, *(cell(r["actions"].get(a)) for r in res.values()))
    t.add_row("torso bend", *(f"{r['lean_max_deg']:.0f}° · {100 * r['lean_share']:.0f} % of the time"
                              for r in res.values()), style="italic")
    _console().print(t)
    if args.json:
        _print_json_last({"scenario": args.scenario, "subjects": res, "repeats": repeats,
                          "seed": args.seed})
    return 0


def cmd_sim_layout(args) -> int:
    from pad.core.anthropometry import subject_set
    from pad.evals.cli import EVAL_DEFAULTS
    from pad.sims.layout import layout_report

    # by default what the scenario's evaluation lays (the others as fine's), its subject table
    # with the training subject, subject 1, first
    test_subjects, train_d, test_d = EVAL_DEFAULTS.get(args.scenario, EVAL_DEFAULTS["fine"])
    args.subjects = args.subjects or test_subjects.split(":")[0]
    args.train_repeats = args.train_repeats or train_d
    args.test_repeats = args.test_repeats or test_d
    try:
        subjects = subject_set(args.subjects)
    except ValueError as e:
        raise UserError(str(e)) from None
    check_scenario(args.scenario)
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    check_png(args.png)
    res = _with_progress(len(seeds), f"laying out {args.scenario} sessions",
                         lambda advance: layout_report(args.scenario, subjects, seeds,
                                                       args.train_repeats, args.test_repeats,
                                                       args.routines, progress=advance))
    from rich.table import Table

    t = Table(title=f"{args.scenario}: layouts with each problem, of {res['layouts']} "
                    f"(seeds {seeds.start}–{seeds.stop - 1})")
    t.add_column("problem")
    t.add_column("all")
    for sid, r in res["subjects"].items():
        t.add_column(f"subject {sid} ({r['height_cm']:.0f} cm, {r['layouts']})")
    for k, v in res["counts"].items():
        t.add_row(k, str(v), *(str(r[k]) for r in res["subjects"].values()))
    _console().print(t)
    print(f"the most any object reaches past the table: its side {res['overhang_cm']['side']} cm, "
          f"its far edge {res['overhang_cm']['far']} cm")
    for k, ex in res["examples"].items():
        for e in ex:
            print(f"  {k}: subject {e['subject']}, session seed {e['session_seed']}: "
                  f"{', '.join(e['objects'])}")
    from pad.plots import table_layouts
    from pad.sims.scenario import TABLE_CORNERS

    png = table_layouts(args.png, [(f"subject {sid}, session seed {s}", feet)
                                   for sid, s, feet in res.pop("first_layouts")],
                        TABLE_CORNERS, title=f"{args.scenario}: each subject's first layout "
                                             f"of seed {seeds.start} (top view)")
    print(f"layouts: {png}")
    if args.json:
        _print_json_last({**res, "png": str(png)})
    return 0


def check_png(path: str, option: str = "--png") -> None:
    """A picture's file name: not a folder, ending in .png (matplotlib would otherwise add the
    suffix, or fail on another one, after the work), its folder made now."""
    if Path(path).is_dir():
        raise UserError(f"{option} {path}: a folder; give the picture's file name")
    if Path(path).suffix.lower() != ".png":
        raise UserError(f"{option} {path}: give a .png file name")
    check_out_folder(str(Path(path).parent), option)
    existed = os.path.lexists(path)   # (a dangling link: not probed through, not removed)
    try:   # writable now, not found out after the work (a folder root may write but /proc not)
        open(path, "ab").close()
    except OSError as e:
        raise UserError(f"{option} {path}: cannot write it ({e.strerror})") from None
    if not existed:
        Path(path).unlink(missing_ok=True)


def check_scenario(name: str) -> None:
    """A simulated scenario's name, checked before anything is rendered."""
    from pad.sims.scenario import SCENARIOS

    if name not in SCENARIOS:
        raise UserError(f"--scenario: unknown scenario {name!r} (known: {', '.join(SCENARIOS)})")


def check_out_folder(out: str, option: str = "--out") -> None:
    """A folder to write into: it, or the nearest of its parents that exists, must be a folder,
    and it is made now (checked before any work, not found out when the first file is
    written: an --out under /proc fails here)."""
    if not out.strip():
        raise UserError(f"{option} is empty: name a folder (. for this one)")
    p = Path(out)
    while not p.exists() and p != p.parent:
        p = p.parent
    if p.exists() and not p.is_dir():
        raise UserError(f"{option} {out}: {p} is a file, not a folder")
    try:
        Path(out).mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise UserError(f"{option} {out}: cannot make the folder ({e.strerror})") from None


def cmd_dataset(args) -> int:
    from pad.core.anthropometry import subject_set
    from pad.sims.dataset import generate

    try:   # (--repeats ≥ 1: its POSITIVE_INT type)
        subjects = subject_set(args.subjects)
    except ValueError as e:
        raise UserError(str(e)) from None
    check_scenario(args.scenario)
    check_out_folder(args.out)
    metas = _with_progress(len(subjects) * args.repeats, f"dataset {args.scenario}",
                           lambda advance: generate(args.scenario, subjects, args.repeats,
                                                    args.seed, Path(args.out), progress=advance))
    frames = sum(m["frames"] for m in metas)
    print(f"wrote {len(metas)} recordings ({frames / 100:.0f} s of demonstration) to {args.out}")
    if args.json:
        _print_json_last({"out": args.out, "recordings": len(metas), "seconds": frames / 100})
    return 0


def run_with_status(title: str, work):
    """Run ``work(progress)`` under a rich status line on stderr; each progress text is shown
    and logged. A ValueError/OSError (a user's bad input or file) becomes a UserError."""
    from rich.console import Console

    err = Console(stderr=True)
    with err.status(title) as status:
        def progress(text: str) -> None:
            status.update(f"[bold]{title}[/]: {text}")
            err.log(text)
        try:
            return work(progress)
        except (ValueError, OSError) as e:
            raise UserError(str(e)) from None


def cmd_eval(args) -> int:
    from pad.evals.cli import run

    check_out_folder(args.out)   # its pictures: a file there fails now, not after the run
    res = run_with_status(f"pad eval {args.eval_cmd}",
                          lambda progress: run(args, progress,
                                               print_md=lambda md: print(md + "\n")))
    for png in res.get("png", []):
        print(f"picture: {png}")
    if args.json:
        from pad.provenance import environment

        _print_json_last({**res, "environment": environment()})
    return 0


def cmd_train(args) -> int:
    from pad.training import train_pad_model

    check_out_folder(args.out)   # the model folder
    model = run_with_status("pad train", lambda progress: train_pad_model(
        args.out, args.objects, args.repeats, args.seed, progress, args.evidence,
        args.votes_from))
    print(f"recognizer model for {len(model.actions)} actions written to {args.out}")
    if args.json:
        _print_json_last({"out": args.out, "actions": list(model.actions),
                          "temperature": model.bank.temperature,
                          "high_level_evidence": model.high_level_evidence,
                          "high_level_votes_from": model.high_level_votes_from})
    return 0


def read_skill_script(path: str):
    """A skill-script file validated against the actions and objects PAD knows, or the
    UserError naming the field (``pad script``, ``pad execute``, ``pad eval execution``)."""
    from pad.core.script import ScriptError, read
    from pad.sims import actions as A
    from pad.sims import catalog

    try:
        return read(path, actions=tuple(A.ACTIONS), objects=tuple(catalog.CATALOG))
    except ScriptError as e:
        raise UserError(str(e)) from None
    except OSError as e:
        raise UserError(f"{path}: {e.strerror}") from None


def read_executable_script(path: str):
    """A skill script the robot can execute (``pad execute``, ``pad eval execution --script``):
    valid, with steps, and each step it would run naming its action and its part."""
    script = read_skill_script(path)
    if not script.steps:
        raise UserError(f"{path}: the script has no steps to execute")
    for i, s in enumerate(script.steps):
        if s.status == "ok" and not (s.action and s.part1):
            raise UserError(f"{path}: steps[{i}]: an 'ok' step needs its action and part1 to be "
                            f"executed, got action {s.action!r}, part1 {s.part1!r}")
    return script


def cmd_script(args) -> int:
    script = read_skill_script(args.file)
    if args.script_cmd == "check":
        n_ok = sum(s.status == "ok" for s in script.steps)
        print(f"{args.file}: valid skill script, {len(script.steps)} steps ({n_ok} with a state)")
        return 0
    from rich.table import Table

    t = Table(title=f"skill script {args.file} (Eq. 5.19): Σ_i = ⟨A, T, P1, P2, S⟩")
    for col in ("i", "A", "T", "P1", "P2", "S = {Dx, Dy, Dz, ψ, θ, φ}"):
        t.add_column(col)
    for row in script.table():
        t.add_row(*row)
    _console().print(t)
    return 0


def _stop_children_on_sigterm() -> None:
    """For commands that run whole demos as child processes (``pad chaos``, ``pad bench
    load``): SIGTERM becomes SystemExit, so ``subprocess.run`` kills the running demo instead of
    leaving it holding the bus's port."""
    import signal

    signal.signal(signal.SIGTERM, lambda *_: sys.exit(128 + signal.SIGTERM))


def _demo_failed(e: RuntimeError) -> int:
    """A child demo that failed (not the user's mistake: a busy port, a crash): one line, exit 1."""
    print(f"pad: error: {e}", file=sys.stderr)
    return 1


def cmd_chaos_sensors(args) -> int:
    from pad.chaos import sensor_faults
    from pad.demo import sensor_params

    sensor_params(args.seed, args.faults, args.silence)   # a typo fails now, not after a demo
    check_out_folder(args.out)
    _stop_children_on_sigterm()
    try:
        res = run_with_status("pad chaos sensors", lambda progress: sensor_faults(
            args.seed, Path(args.out), args.faults, args.silence, progress))
    except RuntimeError as e:
        return _demo_failed(e)
    c, f, k = _console(), res["faulty"], res["clean"]
    c.print(f"sensor faults {res['faults']}, {res['silence']} s silent: steps right "
            f"{f['steps_right']}/{f['steps']} (clean {k['steps_right']}/{k['steps']}); "
            f"rejected {f['rejected']} ({', '.join(f'{n} {v}' for n, v in f['rejected_by'].items() if v)}); "
            f"restarts {f['restarts']}, died {f['died'] or 'none'}; executed "
            f"{res['executed']['faulty']} steps (clean {res['executed']['clean']})")
    for d in f["degraded"]:
        c.print(f"degraded: {d['input']}: {d['problem']}")
    if args.json:
        _print_json_last(res)
    return 0 if res["ok"] else 1


def cmd_chaos_kill(args) -> int:
    from pad.chaos import kills

    actors = [a.strip() for a in args.actors.split(",") if a.strip()] if args.actors else None
    if args.actors and not actors:
        raise UserError(f"--actors {args.actors!r}: no actor named (leave it out for all)")
    check_out_folder(args.out)
    _stop_children_on_sigterm()
    try:
        res = run_with_status("pad chaos kill", lambda progress: kills(
            args.seed, Path(args.out), actors, args.at, progress))
    except RuntimeError as e:
        return _demo_failed(e)
    c = _console()
    from rich.table import Table

    t = Table(title=f"kill -9 at {res['kill_at_s']} s of the demo (seed {res['seed']}): "
                    f"clean run {res['clean']['steps_right']}/6 steps right, "
                    f"{res['clean']['executed']} executed")
    for col in ("actor", "killed at [s]", "restarts", "back in [s]", "rebuilt [s]",
                "caught up [s]", "script", "execution", "ok"):
        t.add_column(col)
    for a, x in res["runs"].items():
        t.add_row(a, f"{x['at_s']:g}" if x["killed"] else f"no: {x['why']}", str(x["restarts"]),
                  ", ".join(f"{v:.2f}" for v in x["restart_s"]) or "-",
                  "-" if x["rebuilt_s"] is None else f"{x['rebuilt_s']:.2f}",
                  "-" if x["caught_up_s"] is None else f"{x['caught_up_s']:.2f}",
                  "identical" if x["same_script"] else "DIFFERS",
                  f"{x['executed']} steps, " + ("the same" if x["same_execution"] else "DIFFERS"),
                  "✓" if x["ok"] else "✗")
    c.print(t)
    c.print(f"{res['same_script']}/{len(res['runs'])} scripts identical to the fault-free run's")
    if args.json:
        _print_json_last(res)
    return 0 if res["ok"] else 1


def cmd_chaos(args) -> int:
    from pad.chaos import flood, flood_demo

    demo = args.graph == "demo"   # (--count ≥ 1: its POSITIVE_INT type)
    check_out_folder(args.out)
    _stop_children_on_sigterm()
    if demo:
        try:
            res = run_with_status("pad chaos flood --graph demo", lambda progress: flood_demo(
                args.count, args.seed, Path(args.out), progress=progress))
        except RuntimeError as e:
            return _demo_failed(e)
        blocked = res["zenoh_blocked_s"]
        worst = max(blocked, key=blocked.get) if blocked else None
        compared = (f"script {'identical' if res['same_script'] else 'CHANGED'}; executed "
                    f"{res['executed']['flooded']} steps (clean {res['executed']['clean']}); "
                    + (f"Zenoh's thread blocked on a full inbox at most {blocked[worst]} s "
                       f"({worst})" if worst else "no inbox ever full"))
    else:
        res = run_with_status("pad chaos flood", lambda progress: flood(
            args.count, args.seed, Path(args.out), progress, args.speed == "realtime"))
        compared = ("the run's figures " + ("unchanged" if res["figures_unchanged"]
                                            else "CHANGED: " + ", ".join(res["changed"])))
    _console().print(
        f"{res['count']} hostile payloads over {len(res['sent_per_key'])} keys"
        f"{' of the demo' if demo else ''} in {res['flood_s']} s; rejected per actor "
        f"{res['rejected']} (expected {res['expected_rejections']}): "
        f"{'all counted' if res['every_rejection_counted'] else 'NOT all counted'}; "
        f"restarts {res['restarts']}, died {res['died'] or 'none'}; {compared}")
    if args.json:
        _print_json_last(res)
    return 0 if res["ok"] else 1


def cmd_actors(args) -> int:
    from pad import actors

    for kind in sorted(actors.ACTORS):
        print(kind)
        for name, tp, default, comment in actors.describe(kind):
            print(f"    {name}: {tp} = {default!r}" + (f"    # {comment}" if comment else ""))
    return 0


def cmd_bench(args) -> int:
    if args.bench_cmd == "bus":
        from pad.bench.bus import main as bench_bus

        return bench_bus(args)
    if args.bench_cmd == "sim":
        from pad.bench.sim import main as bench_sim

        return bench_sim(args)
    if args.bench_cmd == "load":
        from pad.bench.load import main as bench_load

        return bench_load(args)
    if args.bench_cmd == "registration":
        from pad.bench.registration import main as bench_registration

        return bench_registration(args)
    if args.bench_cmd == "recognition":
        from pad.bench.recognition import main as bench_recognition

        return bench_recognition(args)
    raise UserError(f"unknown benchmark {args.bench_cmd!r}")


# --- parser -------------------------------------------------------------------------------------

def _number(kind, low: float, inclusive: bool = True, high: float | None = None):
    """An argparse type: a ``kind`` (int or float) ≥ ``low`` (> when not ``inclusive``) and
    < ``high`` if given; a wrong value is argparse's usage error naming the option."""
    what = "an integer" if kind is int else "a number"
    fmt = (lambda x: f"{x:g}") if kind is float else (lambda x: f"{int(x):d}")
    limits = f"{'≥' if inclusive else '>'} {fmt(low)}" + (f" and < {fmt(high)}"
                                                         if high is not None else "")

    def parse(text: str):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
        if kind is float and not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
        if not (v >= low if inclusive else v > low) or (high is not None and not v < high):
            raise argparse.ArgumentTypeError(f"{text} must be {limits}")
        return v
    parse.__name__ = kind.__name__
    return parse


POSITIVE_INT, COUNT, POSITIVE_S = _number(int, 1), _number(int, 0), _number(float, 0, False)
NONNEG_FLOAT = _number(float, 0)
SEED = _number(int, 0, high=2 ** 32)   # numpy's and scikit-learn's random_state take < 2**32
MIN_RATE = 1e-3   # [Hz] or × real time: slower is a typo (a sleep of 1/1e-300 s overflows)


class Once(argparse.Action):
    """An option that may be given once: argparse keeps the last of a repeated option, which
    for ``--kill a@5 --kill b@9`` would silently drop a fault the user asked for."""

    def __call__(self, parser, namespace, values, option_string=None):
        if getattr(namespace, f"_given_{self.dest}", False):
            parser.error(f"{option_string} given twice ({getattr(namespace, self.dest)!r}, then "
                         f"{values!r}): a run takes one, and the second would replace the first")
        setattr(namespace, f"_given_{self.dest}", True)
        setattr(namespace, self.dest, values)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="pad", description="PAD: robot assembly skills from human "
                                 "demonstration, as actors on a Zenoh bus recorded with Rerun.")
    ap.add_argument("-v", "--verbose", action="store_true", help="log at debug level")
    sub = ap.add_subparsers(dest="cmd", required=True, metavar="COMMAND")

    p = sub.add_parser("demo", help="the main job: run the whole pipeline that exists and report")
    p.add_argument("task", nargs="?", choices=("pad", "table-lift", "bus-check"), default=None,
                   help="pad (default): the demonstration of Table 5.4 to script and execution; "
                        "table-lift: ch. 2, table lifting with a human; bus-check: the "
                        "runtime's own check")
    p.add_argument("--pipeline", default=None, choices=("pad", "table-lift", "bus-check"),
                   help="the same as TASK")
    p.add_argument("--out", default="pad-out/demo", help="output folder (recording, reports)")
    p.add_argument("--seed", type=SEED, default=0)
    p.add_argument("--subject", default="fine:1", help="fine:ID, breakfast:ID or random:N:SEED")
    p.add_argument("--speed", default="realtime", choices=("realtime", "max"),
                   help="real time, or as fast as possible")
    p.add_argument("--frames", type=POSITIVE_INT, default=2000,
                   help="bus-check: frames the source sends")
    p.add_argument("--model", default="pad-out/models/pad-actions",
                   help="the action recognizer's model folder (trained first if missing)")
    p.add_argument("--faults", default="", metavar="SPEC", action=Once,
                   help="sensor faults on the Kinect, glove, force and marker streams, e.g. "
                        "drop=0.2,nan=0.02,dup=0.02,swap=0.02 (issue 8)")
    p.add_argument("--silence", metavar="SENSOR=SECONDS", action=Once,
                   help="that sensor goes silent after so many seconds of the demonstration")
    p.add_argument("--kill", metavar="ACTOR@SECONDS", action=Once,
                   help="kill -9 that actor so many seconds after the sources' go; the launcher "
                        "restarts it and it rebuilds its state from the recording (issue 8)")
    p.add_argument("--replay", metavar="RECORDING",
                   help="no simulator: replay this demo recording's pad/sensor/** streams into "
                        "the recognizers, registrar and compiler and recompile its script")
    p.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    p.set_defaults(fn=cmd_demo)

    p = sub.add_parser("chaos", help="fault injection on a running graph (issue 8)")
    cs = p.add_subparsers(dest="chaos_cmd", required=True)
    q = cs.add_parser("flood", help="malformed payloads over every key the table-lifting graph "
                                    "reads, while it runs; compared with a clean run")
    q.add_argument("--count", type=POSITIVE_INT, default=100_000, help="hostile payloads")
    q.add_argument("--graph", default="table-lift", choices=("table-lift", "demo"),
                   help="table-lift: the lockstep table-lifting graph (its figures compared); "
                        "demo: `pad demo --speed max`, the flood over its first 30 s (its "
                        "script and execution compared)")
    q.add_argument("--speed", default="realtime", choices=("realtime", "max"),
                   help="realtime: the scene at 10 fps (78 s), the flood over its first 50 s; "
                        "max: both as fast as they go (for small counts)")
    q.add_argument("--seed", type=SEED, default=0)
    q.add_argument("--out", default="pad-out/chaos", help="folder for the two recordings")
    q.add_argument("--json", action="store_true")
    q.set_defaults(fn=cmd_chaos)
    q = cs.add_parser("sensors", help="the demo with dropped, NaN, duplicated and "
                                      "out-of-order sensor frames and a sensor going silent; "
                                      "compared with a clean run")
    q.add_argument("--faults", default="drop=0.2,nan=0.02,dup=0.02,swap=0.02", action=Once)
    q.add_argument("--silence", default="glove=25", metavar="SENSOR=SECONDS", action=Once)
    q.add_argument("--seed", type=SEED, default=0)
    q.add_argument("--out", default="pad-out/chaos-sensors", help="folder for the two demos")
    q.add_argument("--json", action="store_true")
    q.set_defaults(fn=cmd_chaos_sensors)
    q = cs.add_parser("kill", help="the demo with each actor in turn killed (kill -9) mid-run: "
                                   "restarted, its state rebuilt, the script unchanged")
    q.add_argument("--actors", default="", help="comma-separated actors (default: all 15)")
    q.add_argument("--at", type=_number(float, 0, False, 1), default=0.4,
                   help="kill time as a fraction of the clean run's perception time")
    q.add_argument("--seed", type=SEED, default=0)
    q.add_argument("--out", default="pad-out/chaos-kill", help="folder for the demos")
    q.add_argument("--json", action="store_true")
    q.set_defaults(fn=cmd_chaos_kill)

    p = sub.add_parser("actor", help="run one actor as this process")
    p.add_argument("kind", help="actor kind (see `pad actors`)")
    p.add_argument("--name", help="instance name (default: the kind)")
    p.add_argument("--param", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--params-json", help="parameters as one JSON object")
    p.add_argument("--no-wait", action="store_true",
                   help="sources start at once instead of waiting for the graph's go")
    p.add_argument("--inbox", type=POSITIVE_INT, default=4096, help="inbox capacity [messages]")
    p.add_argument("--linger", action="store_true",
                   help="when finished, keep the session open until stopped (the launcher's way)")
    p.add_argument("--parent", type=POSITIVE_INT, metavar="PID",
                   help="stop when this parent process is gone (the launcher passes its pid)")
    p.add_argument("--mode", default="peer", choices=("peer", "client"),
                   help="peer (default: talks to the graph's other peers directly too) or client "
                        "(only through the router it connects to: an actor on another host, "
                        "where the peers' loopback addresses are not reachable)")
    _bus_args(p)
    p.set_defaults(fn=cmd_actor)

    p = sub.add_parser("up", help="start a graph file's actors as processes and supervise them")
    p.add_argument("graph", help="graph TOML file")
    p.add_argument("--endpoint", help="rendezvous endpoint (default: the graph's, or "
                                      "$PAD_ENDPOINT, or tcp/127.0.0.1:7447)")
    p.add_argument("--no-table", action="store_true", help="no live status table")
    p.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    p.add_argument("--tls-ca", metavar="PEM", help="mutual TLS on a tls/ --endpoint: the CA "
                                                   "certificate (with --tls-cert, --tls-key), "
                                                   "used by the launcher and every actor it starts")
    p.add_argument("--tls-cert", metavar="PEM", help="mutual TLS: the local processes' certificate")
    p.add_argument("--tls-key", metavar="PEM", help="mutual TLS: its private key")
    p.add_argument("--trusted", default="", metavar="CN,CN",
                   help="with TLS: only certificates with these common names may publish on the "
                        "command keys through the launcher's router (as `pad router --trusted`)")
    p.set_defaults(fn=cmd_up)

    p = sub.add_parser("router", help="run a Zenoh router for a graph spread over machines")
    _bus_args(p)
    p.add_argument("--trusted", default="", metavar="CN,CN",
                   help="with TLS: only certificates with these common names may publish on "
                        "the command keys (pad/script/**, pad/robot/**); everything else stays open")
    p.set_defaults(fn=cmd_router)

    p = sub.add_parser("replay", help="re-publish a recording's messages with their timing")
    p.add_argument("file")
    p.add_argument("--speed", default="1", help="time factor, or 'max' (default 1 = as recorded)")
    p.add_argument("--only", action="append", default=[], metavar="GLOB",
                   help="replay only keys matching (repeatable), e.g. 'pad/sensor/**'")
    p.add_argument("--replace", action="append", default=[], metavar="GLOB",
                   help="replay these keys and mute the live publishers on them (repeatable)")
    p.add_argument("--loop", action="store_true")
    p.add_argument("--wait-subscribers", type=NONNEG_FLOAT, default=2.0, metavar="S",
                   help="wait up to S seconds for subscribers on every key before sending")
    p.add_argument("--json", action="store_true")
    _bus_args(p)
    p.set_defaults(fn=cmd_replay)

    p = sub.add_parser("rrd", help="inspect recordings")
    rs = p.add_subparsers(dest="rrd_cmd", required=True)
    q = rs.add_parser("info", help="keys, counts, rates and time span of a recording")
    q.add_argument("file")
    q.add_argument("--json", action="store_true")
    q.set_defaults(fn=cmd_rrd_info)

    p = sub.add_parser("topic", help="look at the live bus (like ros2 topic)")
    ts = p.add_subparsers(dest="topic_cmd", required=True)
    q = ts.add_parser("list", help="keys seen and their rates, and the actors alive")
    q.add_argument("key", nargs="?", default="pad/**")
    q.add_argument("--duration", type=POSITIVE_S, default=2.0, help="listen this long [s]")
    q.add_argument("--json", action="store_true")
    _bus_args(q)
    q = ts.add_parser("echo", help="print decoded messages")
    q.add_argument("key")
    q.add_argument("--count", type=COUNT, default=0, help="stop after N messages")
    q.add_argument("--timeout", type=NONNEG_FLOAT, default=0.0, help="stop after S seconds")
    _bus_args(q)
    q = ts.add_parser("hz", help="measure a key's rate")
    q.add_argument("key")
    q.add_argument("--duration", type=POSITIVE_S, default=5.0)
    q.add_argument("--window", type=POSITIVE_S, default=2.0)
    q.add_argument("--json", action="store_true")
    _bus_args(q)
    q = ts.add_parser("pub", help="publish a message given as JSON fields")
    q.add_argument("key")
    q.add_argument("--schema", required=True, help="schema name, e.g. pad.ForceFrame")
    q.add_argument("--data", required=True, help="fields as JSON; arrays as nested lists")
    q.add_argument("--count", type=POSITIVE_INT, default=1)
    q.add_argument("--rate", type=NONNEG_FLOAT, default=0.0, help="[Hz]; 0 = back to back")
    q.add_argument("--src", default="cli", help="source name in the header")
    _bus_args(q)
    p.set_defaults(fn=cmd_topic)

    p = sub.add_parser("actors", help="list the actor kinds and their parameters")
    p.set_defaults(fn=cmd_actors)

    p = sub.add_parser("sim", help="the simulator's own checks")
    ss = p.add_subparsers(dest="sim_cmd", required=True)
    q = ss.add_parser("separability", help="how separable the actions are on motion alone")
    q.add_argument("--subjects", default="fine", help="breakfast | fine | random:N:SEED; the "
                                                     "first subject trains, the others test")
    q.add_argument("--train", type=POSITIVE_INT, default=10,
                   help="executions per action, training subject")
    q.add_argument("--test", type=POSITIVE_INT, default=8,
                   help="executions per action, each test subject")
    q.add_argument("--seed", type=SEED, default=0)
    q.add_argument("--png", default="pad-out/separability.png", help="confusion matrices picture")
    q.add_argument("--json", action="store_true")
    q.set_defaults(fn=cmd_sim)

    q = ss.add_parser("reach", help="how far each subject's arm misses the asked hand path")
    q.add_argument("--scenario", default="fine", help="pad | four-step | fine | pad-actions | "
                                                      "breakfast | assembly")
    q.add_argument("--subjects", default="fine", help="breakfast | fine | random:N:SEED; the "
                                                     "first as a training session, the others "
                                                     "as test sessions")
    q.add_argument("--repeats", type=POSITIVE_INT, default=None,
                   help="repeats of the scenario's actions (default 2; an assembly routine is "
                        "performed once)")
    q.add_argument("--seed", type=SEED, default=0)
    q.add_argument("--json", action="store_true")
    q.set_defaults(fn=cmd_sim_reach)

    q = ss.add_parser("layout", help="is every layout a table one could lay: objects clear of "
                                     "each other, on the table, parts not behind others")
    q.add_argument("--scenario", default="fine", help="pad | four-step | fine | pad-actions | "
                                                      "breakfast | assembly")
    q.add_argument("--subjects", default=None, help="breakfast | fine | random:N:SEED; the "
                                                   "first as the training subject, the others "
                                                   "as test subjects (default: the scenario's "
                                                   "evaluation's, breakfast or fine)")
    q.add_argument("--seeds", type=POSITIVE_INT, default=40,
                   help="evaluation seeds, from --first-seed")
    q.add_argument("--first-seed", type=SEED, default=0)
    q.add_argument("--train-repeats", type=POSITIVE_INT, default=None,
                   help="the training subject's repeats (default: the evaluations', 10, "
                        "breakfast 6)")
    q.add_argument("--test-repeats", type=POSITIVE_INT, default=None,
                   help="each test subject's repeats (default: the evaluations', 4, "
                        "breakfast 3)")
    q.add_argument("--routines", type=POSITIVE_INT, default=8,
                   help="assembly: routines per subject (as `pad eval routines`)")
    q.add_argument("--png", default="pad-out/layouts.png",
                   help="picture of each subject's first layout")
    q.add_argument("--json", action="store_true")
    q.set_defaults(fn=cmd_sim_layout)

    p = sub.add_parser("dataset", help="simulated training and test sets")
    ds = p.add_subparsers(dest="dataset_cmd", required=True)
    q = ds.add_parser("generate", help="render demonstrations and write their sensor streams")
    q.add_argument("--scenario", required=True, help="pad | four-step | fine | pad-actions | breakfast")
    q.add_argument("--subjects", default="fine", help="breakfast | fine | fine:1,2 | random:N:SEED")
    q.add_argument("--repeats", type=POSITIVE_INT, default=1)
    q.add_argument("--seed", type=SEED, default=0)
    q.add_argument("--out", required=True)
    q.add_argument("--json", action="store_true")
    q.set_defaults(fn=cmd_dataset)

    from pad.core.sequence import EVIDENCE, VOTES_FROM
    from pad.evals.cli import OBJECT_CONFUSION, add_parsers as add_eval_parsers

    p = sub.add_parser("script", help="skill-script files")
    ss = p.add_subparsers(dest="script_cmd", required=True)
    for name, text in (("show", "print a script as the table of Eq. 5.19"),
                       ("check", "validate a (hand-edited) script")):
        q = ss.add_parser(name, help=text)
        q.add_argument("file")
        q.set_defaults(fn=cmd_script)

    p = sub.add_parser("execute", help="run a skill script on the simulated Baxter, through the "
                                       "executor actor")
    p.add_argument("file", help="a pad.SkillScript JSON file (`pad demo` writes one)")
    p.add_argument("--seed", type=SEED, default=0, help="table layout, tracker noise, calibration")
    p.add_argument("--out", default="pad-out/execute", help="output folder (the recording)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(fn=lambda a: __import__("pad.execute_cmd", fromlist=["run_execute"])
                   .run_execute(a))

    p = sub.add_parser("train", help="train the PAD action recognizer (subject 1, simulated)")
    p.add_argument("--out", default="pad-out/models/pad-actions")
    p.add_argument("--repeats", type=POSITIVE_INT, default=6,
                   help="training sessions of the 9 actions")
    p.add_argument("--objects", default=str(OBJECT_CONFUSION),
                   help="the object recognizer's measured confusion (JSON)")
    p.add_argument("--seed", type=SEED, default=0)
    p.add_argument("--evidence", choices=EVIDENCE, default="soft",
                   help="what the high-level HMM is trained on and given of each step: the "
                        "share of its windows deciding each action (soft) or its decided "
                        "triple (hard)")
    p.add_argument("--votes-from", choices=VOTES_FROM, default="mid",
                   help="whose window decisions the high-level HMM observes, with the step's "
                        "part and tool: the action HMMs' (low) or the Bayesian model's (mid)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(fn=cmd_train)

    add_eval_parsers(sub, cmd_eval)

    p = sub.add_parser("schemas", help="print the key and schema reference")
    p.add_argument("--markdown", action="store_true")
    p.set_defaults(fn=cmd_schemas)

    p = sub.add_parser("bench", help="benchmarks (ratios against a baseline in the same run)")
    bs = p.add_subparsers(dest="bench_cmd", required=True)
    q = bs.add_parser("bus", help="PAD's bus layer against raw zenoh + msgpack")
    q.add_argument("--count", type=POSITIVE_INT, default=100_000,
                   help="messages per throughput run")
    q.add_argument("--pings", type=POSITIVE_INT, default=2000, help="round trips per latency run")
    q.add_argument("--repeats", type=POSITIVE_INT, default=5, help="alternating rounds (median)")
    q.add_argument("--json", action="store_true")
    q.set_defaults(fn=cmd_bench)
    q = bs.add_parser("recognition", help="the online recognition stack against hmmlearn score()")
    q.add_argument("--seed", type=SEED, default=0)
    q.add_argument("--repeats", type=POSITIVE_INT, default=3, help="training session repeats")
    q.add_argument("--frames", type=POSITIVE_INT, default=4000, help="frames through the stack")
    q.add_argument("--baseline-frames", type=POSITIVE_INT, default=600,
                   help="frames through hmmlearn")
    q.add_argument("--rounds", type=POSITIVE_INT, default=5, help="alternating rounds (median)")
    q.add_argument("--json", action="store_true")
    q.set_defaults(fn=cmd_bench)
    q = bs.add_parser("registration", help="the nut's state estimate, multi-start ICP and "
                                           "RANSAC seeds against one thread / one start")
    q.add_argument("--seed", type=SEED, default=0)
    q.add_argument("--repeats", type=POSITIVE_INT, default=5, help="alternating rounds (median)")
    q.add_argument("--json", action="store_true")
    q.set_defaults(fn=cmd_bench)
    q = bs.add_parser("load", help="parallel real-time demonstrations: how many one machine "
                                   "sustains, and which stage falls behind (issue 8)")
    q.add_argument("--max", type=POSITIVE_INT, default=3, help="up to this many demonstrations at once")
    q.add_argument("--out", default="pad-out/load", help="folder for the demos' outputs")
    q.add_argument("--json", action="store_true")
    q.set_defaults(fn=cmd_bench)
    q = bs.add_parser("sim", help="the simulated demonstrator and body sensors against real time")
    q.add_argument("--seed", type=SEED, default=0)
    q.add_argument("--json", action="store_true")
    q.set_defaults(fn=cmd_bench)
    return ap


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    try:
        return args.fn(args) or 0
    except UserError as e:
        print(f"pad: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except (FileExistsError, NotADirectoryError, IsADirectoryError, PermissionError,
            FileNotFoundError, UnicodeDecodeError) as e:
        # a path the user gave that is the wrong kind of thing (a file where a folder goes), one
        # that cannot be made (an --out under /proc), or a file that is not text (each reader
        # names it where it can; this is the fallback)
        print(f"pad: error: {one_line(e)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # `pad ... | head`
        sys.stderr.close()
        return 0
    except Exception as e:   # (after BrokenPipeError, an Exception too)
        import zenoh

        from pad.recording import RecordingError

        if isinstance(e, RecordingError):   # a file given as a recording that is not one
            print(f"pad: error: {one_line(e)}", file=sys.stderr)
            return EXIT_USAGE
        if not isinstance(e, zenoh.ZError):
            raise
        # a key expression or endpoint zenoh refused (`pad topic echo 'a//b'`)
        from pad.bus.session import zenoh_reason

        print(f"pad: error: zenoh: {zenoh_reason(e)}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
