"""``pad replay``: re-publish a recording's raw payloads on their keys, with the recorded timing.

The bytes are put unchanged, so a subscriber cannot tell a replayed message from the original.
Messages leave in the recorder's arrival order, spaced as they arrived (``speed`` 2 = twice as
fast, ``max`` = no waiting). ``--only`` restricts which keys are replayed; ``--replace`` also
declares the liveliness token ``pad/replaced/<key>`` for each replayed key, and live publishers
on those keys mute themselves while it exists: the recording stands in for the live source.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import zenoh

from pad.bus import keys, raw_publisher
from pad.recording import RawRow

#: Keys not replayed unless asked for with --only: the runtime's own chatter.
DEFAULT_EXCLUDE = (keys.STATUS_ALL, keys.ERROR_ALL)


@dataclass(frozen=True)
class ReplayPlan:
    rows: list[RawRow]
    replaced: tuple[str, ...]   # keys whose live publishers are muted


def plan(rows: list[RawRow], only: tuple[str, ...] = (), replace: tuple[str, ...] = ()) -> ReplayPlan:
    """Choose the rows to replay (pure: tested without a bus)."""
    def chosen(key: str) -> bool:
        if only or replace:
            return any(keys.glob_match(key, g) for g in only + replace)
        return not any(keys.glob_match(key, g) for g in DEFAULT_EXCLUDE)

    sel = [r for r in rows if chosen(r.key)]
    replaced = tuple(sorted({r.key for r in sel if any(keys.glob_match(r.key, g) for g in replace)}))
    return ReplayPlan(sel, replaced)


def run_replay(session: zenoh.Session, p: ReplayPlan, *, speed: float | None = 1.0,
               loop: bool = False, wait_subscribers_s: float = 2.0,
               should_stop=lambda: False, on_no_subscriber=None) -> int:
    """Publish the plan; ``speed`` None = as fast as possible. Returns messages sent.
    It starts once every key has a subscriber, or after ``wait_subscribers_s``; then
    ``on_no_subscriber(keys)`` is called once with the keys that still have none (they are sent
    anyway: a subscriber may come later)."""
    pubs = {k: raw_publisher(session, k) for k in dict.fromkeys(r.key for r in p.rows)}
    tokens = [session.liveliness().declare_token(keys.REPLACED.format(key=k)) for k in p.replaced]
    sent = 0
    try:
        deadline = time.monotonic() + wait_subscribers_s
        while time.monotonic() < deadline and not all(
                pub.matching_status.matching for pub in pubs.values()):
            time.sleep(0.02)
        unheard = [k for k, pub in pubs.items() if not pub.matching_status.matching]
        if unheard and on_no_subscriber is not None:
            on_no_subscriber(unheard)
        if p.replaced:
            time.sleep(0.2)  # let live publishers see the replacement tokens first
        while True:
            if not p.rows:
                break
            t0_rec, t0_wall = p.rows[0].recv_ns, time.monotonic()
            for r in p.rows:
                if should_stop():
                    return sent
                if speed:
                    due = t0_wall + (r.recv_ns - t0_rec) / 1e9 / speed
                    while (delay := due - time.monotonic()) > 0:   # a slow replay's long gap
                        if should_stop():                          # still stops at once
                            return sent
                        time.sleep(min(delay, 0.1))
                pubs[r.key].put(r.payload)
                sent += 1
            if not loop:
                break
    finally:
        for t in tokens:
            t.undeclare()
        for pub in pubs.values():
            pub.undeclare()
    return sent
