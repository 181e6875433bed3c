"""``pad execute FILE``: a skill script played through the executor actor on the bus (the
``pad-execute`` graph), then each step's outcome from the recording: done or failed (and why),
repetitions, the tracked state's distance from S'."""
from __future__ import annotations

import json
from pathlib import Path


def execution_report(rows) -> list[dict]:
    """The last progress event of each step, from a recording's ``pad/robot/progress`` rows."""
    from pad import schemas as S

    last: dict[int, dict] = {}
    for r in rows:
        if r.key == "pad/robot/progress":
            m = S.decode(r.payload)[1]
            last[m.step] = {"step": m.step, "action": m.action, "status": m.status,
                            "repetitions": m.repetition, "reason": m.reason,
                            "state_error_mm": None if m.state_error_mm < 0 else m.state_error_mm,
                            "state_error_deg": None if m.state_error_deg < 0
                            else m.state_error_deg}
    return [last[k] for k in sorted(last)]


def print_report(console, steps: list[dict], title: str) -> None:
    from rich.table import Table

    t = Table(title=title)
    for col in ("step", "action", "outcome", "repetitions", "tracked state off by"):
        t.add_column(col)
    for s in steps:
        outcome = "[green]done[/]" if s["status"] == "done" else f"[red]failed[/]: {s['reason']}"
        err = ("—" if s["state_error_mm"] is None
               else f"{s['state_error_mm']:.1f} mm, {s['state_error_deg']:.1f}°")
        t.add_row(str(s["step"] + 1), s["action"], outcome, str(s["repetitions"]), err)
    console.print(t)


def run_execute(args) -> int:
    from pad.cli import (_console, _print_json_last, check_out_folder, read_executable_script,
                         run_graph)
    from pad.demo import _with_params, bundled_graph
    from pad.recording import read_raw

    script = read_executable_script(args.file)
    check_out_folder(args.out)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rrd = out / "recording.rrd"
    g = _with_params(bundled_graph("pad-execute"), recorder={"out": str(rrd)},
                     script_player={"file": str(args.file)}, executor={"seed": args.seed})
    console = _console()
    console.print(f"[bold]pad execute[/]: {args.file} ({len(script.steps)} steps) on the "
                  "simulated Baxter")
    summary = run_graph(g, table=console.is_terminal)
    stopped = bool(summary.get("stop_requested"))   # Ctrl-C / SIGTERM cut it short
    if stopped and not rrd.is_file():
        console.print("pad execute: stopped before the recording began; nothing to report")
        return 130
    steps = execution_report(read_raw(rrd))
    print_report(console, steps, f"execution of {args.file}")
    done = sum(s["status"] == "done" for s in steps)
    stopped = stopped and done < len(script.steps)   # (not if it had finished)
    console.print(f"{done}/{len(script.steps)} steps done; recording: {rrd}; graph wall time "
                  f"{summary['wall_s']:.1f} s" + ("; stopped before the script's end"
                                                  if stopped else ""))
    if args.json:
        _print_json_last({"file": str(args.file), "steps": steps, "done": done,
                          "of": len(script.steps), "recording": str(rrd),
                          "wall_s": summary["wall_s"], "stopped": stopped})
    return 130 if stopped else 0 if done == len(script.steps) else 1
