"""Regenerate the README's generated sections.

``python -m pad.bench.update_readme [--bus F] [--sim F] [--separability F]``: the schema reference
comes from ``pad schemas --markdown``; each figure table from the JSON line that ``pad bench bus
--json``, ``pad bench sim --json`` or ``pad sim separability --json`` printed into file F.
"""
from __future__ import annotations

import json
import re
from pathlib import Path

from pad.cli import schema_reference

README = Path(__file__).resolve().parent.parent / "README.md"


def _replace(text: str, name: str, body: str) -> str:
    pat = re.compile(rf"(<!-- {name}:start -->\n).*?(<!-- {name}:end -->)", re.S)
    return pat.sub(lambda m: m.group(1) + body.rstrip() + "\n" + m.group(2), text)


def bench_table(res: dict) -> str:
    rows = [
        "| figure | raw zenoh+msgpack | PAD | PAD / raw | target |",
        "|---|---|---|---|---|",
        f"| throughput, bus layer (msg/s) | {res['throughput_raw_msg_s']:,} | "
        f"{res['throughput_pad_bus_msg_s']:,} | {res['ratio_throughput_bus']:.2f} "
        f"({min(res['ratio_throughput_bus_rounds']):.2f}–{max(res['ratio_throughput_bus_rounds']):.2f}) | ≥ 0.75 |",
        f"| throughput, into an actor (msg/s) | {res['throughput_raw_msg_s']:,} | "
        f"{res['throughput_pad_actor_msg_s']:,} | {res['ratio_throughput_actor']:.2f} "
        f"({min(res['ratio_throughput_actor_rounds']):.2f}–{max(res['ratio_throughput_actor_rounds']):.2f}) | |",
    ]
    for kind, name in (("b2b", "back to back"), ("paced", "at 20 Hz")):
        rows.append(f"| round trip p50 {name} (ms) | {res[f'rtt_raw_{kind}_p50_ms']:.3f} | "
                    f"{res[f'rtt_pad_{kind}_p50_ms']:.3f} | {res[f'ratio_rtt_{kind}_p50']:.2f} | ≤ 1.5 |")
        rows.append(f"| round trip p99 {name} (ms) | {res[f'rtt_raw_{kind}_p99_ms']:.3f} | "
                    f"{res[f'rtt_pad_{kind}_p99_ms']:.3f} | | |")
    rows.append("")
    rows.append(f"({res['message_bytes']} B messages, {res['count']:,} per throughput run, "
                f"{res['pings']} round trips, {res['repeats']} rounds, {res['cores']} cores.)")
    return "\n".join(rows)


def sim_table(res: dict) -> str:
    return "\n".join([
        "| figure | value | target |", "|---|---|---|",
        f"| demonstrator + Kinect/glove/force, × real time | {res['x_realtime_total']} | ≥ 20 |",
        f"| body sensor models alone, × real time | {res['x_realtime_sensors']} | |",
        f"| IK palm error on the commanded paths, p50 / p95 / max (mm) | "
        f"{res['ik_palm_error_mm_p50']} / {res['ik_palm_error_mm_p95']} / {res['ik_palm_error_mm_max']} | |",
        f"| RGB-D frame at 320×240: render, noise, point cloud (ms) | {res['rgbd_frame_ms_320x240']} | ≤ 100 |",
        f"| RGB-D frame at 640×480 (ms) | {res['rgbd_frame_ms_640x480']} | |",
        "", f"({res['demonstration_s']} s of demonstration by the five subjects of Table 4.8.)"])


def separability_table(res: dict) -> str:
    rows = ["| group | channel | accuracy | chance | meant to be |", "|---|---|---|---|---|"]
    for name, r in res["groups"].items():
        rows.append(f"| {name} | {r['channel']} | {r['accuracy']:.2f} | {r['chance']:.2f} | "
                    f"{'hard (≤ 0.75)' if r['hard'] else 'easy'} |")
    rows.append("")
    rows.append(f"(Nearest centroid, trained on subject {res['subjects'][0]} with {res['train']} "
                f"executions per action, tested on subjects {', '.join(res['subjects'][1:])} with "
                f"{res['test']} each.)")
    return "\n".join(rows)


def _last_json(path: str) -> dict:
    return json.loads(Path(path).read_text().strip().splitlines()[-1])


def main() -> None:
    import argparse

    ap = argparse.ArgumentParser()
    ap.add_argument("--bus")
    ap.add_argument("--sim")
    ap.add_argument("--separability")
    args = ap.parse_args()
    text = README.read_text()
    text = _replace(text, "schema-reference", schema_reference(markdown=True))
    if args.bus:
        text = _replace(text, "bench-bus", bench_table(_last_json(args.bus)))
    if args.sim:
        text = _replace(text, "bench-sim", sim_table(_last_json(args.sim)))
    if args.separability:
        text = _replace(text, "separability", separability_table(_last_json(args.separability)))
    README.write_text(text)


if __name__ == "__main__":
    main()
