"""Regenerate the README's generated sections: ``python -m pad.bench.update_readme [bench.json]``.

The schema reference comes from ``pad schemas --markdown``; the bus figures from the JSON line that
``pad bench bus --json`` printed (a file holding that output).
"""
from __future__ import annotations

import json
import re
import sys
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


def main() -> None:
    text = README.read_text()
    text = _replace(text, "schema-reference", schema_reference(markdown=True))
    if len(sys.argv) > 1:
        last = Path(sys.argv[1]).read_text().strip().splitlines()[-1]
        text = _replace(text, "bench-bus", bench_table(json.loads(last)))
    README.write_text(text)


if __name__ == "__main__":
    main()
