"""Zenoh session configuration and PAD's publisher: the only place Zenoh is opened.

Default topology (a laptop needs nothing else): ``pad up`` hosts the rendezvous — a Zenoh router
listening on ``tcp/127.0.0.1:7447`` — and every actor is a peer that connects to it, with multicast
scouting off. Peers learn about each other from the router (gossip) and then talk directly.
For a graph over several machines, run ``pad router --listen tcp/0.0.0.0:7447`` on one host and
start actors elsewhere with ``--connect tcp/<host>:7447``.
"""
from __future__ import annotations

import json
import logging
import os
import re
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable

import zenoh

from pad import schemas as S

from . import keys

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
MSGPACK = zenoh.Encoding("application/msgpack")
BLOCK_CLOSE_US = 60_000_000   # [µs] see to_zenoh()  # Zenoh 1.10 has no predefined constant for it
log = logging.getLogger("pad.bus")
ENV_ENDPOINT = "PAD_ENDPOINT"   # overrides the default endpoint (tests run graphs side by side)
_time_ns = time.time_ns
_monotonic = time.monotonic
#: [s] a session that connects somewhere and has reached no router or peer this long after it was
#: asked to open logs a warning (Zenoh keeps retrying, silently: a client's open blocks meanwhile)
UNREACHED_WARN_S = 5.0
#: a lossless publisher keeps what it published in the last CACHE_S seconds (at most
#: CACHE_BYTES), so a recorder restarted after a kill can fetch what it missed (bus.history)
CACHE_S = 30.0
CACHE_BYTES = 64_000_000


def default_endpoint() -> str:
    return os.environ.get(ENV_ENDPOINT, DEFAULT_ENDPOINT)


@dataclass(frozen=True)
class BusConfig:
    """How a process joins the bus.

    mode : ``"peer"`` for actors, ``"router"`` for the launcher's rendezvous and ``pad router``.
    connect : endpoints to connect to (``tcp/host:port``); peers default to the graph endpoint.
    listen : endpoints to listen on; peers default to an ephemeral loopback port.
    """

    mode: str = "peer"
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    extra: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def for_actor(cls, connect: tuple[str, ...] = (), listen: tuple[str, ...] = ()) -> "BusConfig":
        return cls("peer", tuple(connect) or (default_endpoint(),), tuple(listen))

    @classmethod
    def for_router(cls, listen: tuple[str, ...] = (), connect: tuple[str, ...] = ()) -> "BusConfig":
        return cls("router", tuple(connect), tuple(listen) or (default_endpoint(),))

    def to_zenoh(self) -> zenoh.Config:
        if self.mode not in ("peer", "router", "client"):
            raise ValueError(f"bus mode {self.mode!r} is not peer, router or client")
        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps(self.mode))
        conf.insert_json5("scouting/multicast/enabled", "false")
        listen = list(self.listen) or (["tcp/127.0.0.1:0"] if self.mode == "peer" else [])
        conf.insert_json5("listen/endpoints", json.dumps(listen))
        if self.connect:
            conf.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
            # keep retrying the rendezvous instead of failing when it is not up yet
            conf.insert_json5("connect/timeout_ms", "-1")
            conf.insert_json5("connect/exit_on_failure", "false")
        # A blocked lossless put closes the link after this long (Zenoh's default: 5 s, which a
        # recorder catching up at full speed can exceed, losing the link and what was in it).
        conf.insert_json5("transport/link/tx/queue/congestion_control/block/wait_before_close",
                          str(BLOCK_CLOSE_US))
        for k, v in self.extra.items():
            conf.insert_json5(k, json.dumps(v))
        return conf


#: The shape of a Zenoh locator: PROTOCOL/ADDRESS:PORT, optionally with Zenoh's ?metadata or
#: #configuration suffix, or unixsock-stream/PATH (the address itself is left to Zenoh).
_ENDPOINT = re.compile(r"^(?:(tcp|udp|tls|quic|ws)/[^\s/?#].*?:(\d{1,5})|unixsock-stream/.+?)"
                       r"(?:[?#].*)?$")


def check_endpoint(endpoint: str) -> None:
    """A ValueError naming ``endpoint`` unless it is a locator Zenoh can open (checked here so
    that a typo reads as one line, not as Zenoh's JSON5 error with its Rust source path)."""
    m = _ENDPOINT.match(endpoint)
    if not m or (m.group(2) is not None and int(m.group(2)) > 65535):
        raise ValueError(f"endpoint {endpoint!r} is not PROTOCOL/HOST:PORT with a port ≤ 65535 "
                         "(e.g. tcp/127.0.0.1:7447; PROTOCOL tcp, udp, tls, quic or ws) or "
                         "unixsock-stream/PATH")


def zenoh_reason(e: BaseException) -> str:
    """Zenoh's error as one line for a user: its first line, without the Rust source path and
    the JSON5 wrapping it comes in."""
    text = (str(e).strip().splitlines() or [type(e).__name__])[0]
    text = re.sub(r"\s+at /\S+\.rs:\d+\.?", "", text)
    m = re.search(r'msg: "(.*?)"', text)
    return (m.group(1) if m else text).strip().rstrip(".")


def open_session(cfg: BusConfig, *,
                 warn_after_s: float | None = UNREACHED_WARN_S) -> zenoh.Session:
    """Open a Zenoh session; a clear error when an endpoint is mistyped or e.g. the listen port
    is taken, naming the endpoints it was given. When it connects somewhere and has reached no
    router or peer after ``warn_after_s`` (None: never), one warning says so; Zenoh goes on
    retrying (a client's open blocks until the router answers)."""
    for ep in (*cfg.listen, *cfg.connect):
        try:
            check_endpoint(ep)
        except ValueError as e:
            raise ConnectionError(f"cannot open the bus: {e}") from None
    where = "; ".join(filter(None, (cfg.listen and f"listen {', '.join(cfg.listen)}",
                                    cfg.connect and f"connect {', '.join(cfg.connect)}")))
    conf = cfg.to_zenoh()
    opened: list[zenoh.Session] = []
    timer = None
    if cfg.connect and warn_after_s is not None:
        timer = threading.Timer(warn_after_s, _warn_unreached, (cfg, opened, warn_after_s))
        timer.daemon = True
        timer.start()
    try:
        opened.append(zenoh.open(conf))
    except BaseException as e:   # (a Ctrl-C in a client's blocked open too: no warning later)
        if timer is not None:
            timer.cancel()
        if isinstance(e, zenoh.ZError):
            raise ConnectionError(f"cannot open the bus "
                                  f"({', '.join(filter(None, (cfg.mode, where)))}): "
                                  f"{zenoh_reason(e)}") from None
        raise
    return opened[0]


def reached(session: zenoh.Session) -> bool:
    """Whether ``session`` is linked to at least one router or peer."""
    return bool(session.info.routers_zid() or session.info.peers_zid())


def _warn_unreached(cfg: BusConfig, opened: list, after_s: float) -> None:
    """The one warning of :func:`open_session` when nothing answered at ``cfg.connect``: a client
    still blocked in Zenoh's open, or a peer that is open but alone."""
    try:
        if opened and (opened[0].is_closed() or reached(opened[0])):
            return
    except zenoh.ZError:   # closed meanwhile
        return
    log.warning("bus (%s) connecting to %s: nothing answered in %.0f s; Zenoh keeps trying "
                "(is `pad up` or `pad router` running there, and is the endpoint right?)",
                cfg.mode, ", ".join(cfg.connect), after_s)


class Tokens:
    """The names of the live liveliness tokens under ``prefix`` (``pad/alive/``, ``pad/replaced/``).

    One liveliness subscriber with history keeps the set current; :meth:`wait_for` blocks until
    some names are all present. Used for the launcher's readiness barrier and for the keys a
    replay stands in for (a :class:`Publisher` on a replaced key mutes its own puts).
    """

    def __init__(self, session: zenoh.Session, prefix: str):
        self._names: set[str] = set()
        self._cond = threading.Condition()
        n = len(prefix)

        def on_token(sample: zenoh.Sample) -> None:
            name = str(sample.key_expr)[n:]
            with self._cond:
                if sample.kind == zenoh.SampleKind.PUT:
                    self._names.add(name)
                else:
                    self._names.discard(name)
                self._cond.notify_all()

        self._sub = session.liveliness().declare_subscriber(prefix + "**", on_token, history=True)

    def __contains__(self, name: str) -> bool:
        return name in self._names

    def wait_for(self, names: set[str], timeout_s: float) -> set[str]:
        """Block until every name in ``names`` is live (or the timeout); return the missing ones."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while not names <= self._names and time.monotonic() < deadline:
                self._cond.wait(deadline - time.monotonic())
            return names - self._names

    def undeclare(self) -> None:
        self._sub.undeclare()


def replaced_keys(session: zenoh.Session) -> Tokens:
    """Data keys a running replay stands in for (``pad replay --replace``)."""
    return Tokens(session, keys.REPLACED.format(key=""))


class Publisher:
    """Publishes one schema on one key, stamping the common header.

    Lossless keys use reliable delivery with blocking congestion control (a slow subscriber slows
    the publisher rather than losing data); lossy ones drop under congestion.
    """

    def __init__(self, session: zenoh.Session, key: str, schema: type, src: str, *,
                 lossless: bool = True, replaced: Tokens | None = None,
                 on_put: Callable[[], None] | None = None):
        if "*" in key or "$" in key:
            raise ValueError(f"{key!r} is a key pattern; a publisher puts on one key")
        self.key, self.schema, self.src = key, schema, src
        self._prefix = S.header_prefix(schema, src)
        self._encode = S.encoder(schema)
        self.seq = 0
        self.muted = 0
        #: messages still to regenerate without publishing: a restarted actor's outputs that its
        #: killed predecessor already published (bus.history); their sequence numbers are kept
        self.suppress = 0
        self._replaced = replaced
        self._on_put = on_put
        self._pub = session.declare_publisher(
            key,
            congestion_control=zenoh.CongestionControl.BLOCK if lossless else zenoh.CongestionControl.DROP,
            reliability=zenoh.Reliability.RELIABLE if lossless else zenoh.Reliability.BEST_EFFORT,
            encoding=MSGPACK)
        self._put = self._pub.put
        #: (monotonic s, seq, payload) of the last CACHE_S seconds; None for a lossy key
        self.cache: deque | None = deque() if lossless else None
        self._cache_bytes = 0

    def _remember(self, seq: int, payload: bytes) -> None:
        cache, now = self.cache, _monotonic()
        cache.append((now, seq, payload))
        self._cache_bytes += len(payload)
        while cache and (cache[0][0] < now - CACHE_S or self._cache_bytes > CACHE_BYTES):
            self._cache_bytes -= len(cache.popleft()[2])

    def cached_after(self, seq: int) -> list[bytes]:
        """The cached payloads with a sequence number above ``seq``, in order (safe from
        another thread: the copy is one C-level pass under the GIL)."""
        return [p for _t, s, p in list(self.cache or ()) if s > seq]

    def put(self, msg: Any, t_src: int | None = None) -> bool:
        """Publish ``msg`` (an instance of the schema); ``t_src`` [ns] defaults to now.

        Returns False (and counts it) when a replay stands in for this key. A message a killed
        predecessor already published (``suppress``) takes its sequence number, unpublished.
        """
        if type(msg) is not self.schema:
            raise TypeError(f"{self.key} carries {self.schema.SCHEMA}, not {type(msg).__name__}")
        if self.suppress:
            self.suppress -= 1
            self.seq += 1
            return True
        if self._replaced is not None and self.key in self._replaced:
            self.muted += 1
            return False
        now = _time_ns()
        seq = self.seq
        payload = self._encode(self._prefix, msg, seq, now if t_src is None else t_src, now)
        self._put(payload)
        if self.cache is not None:
            self._remember(seq, payload)
        self.seq = seq + 1
        if self._on_put is not None:
            self._on_put()
        return True

    @property
    def catching_up(self) -> bool:
        """True while the restarted actor is regenerating what was already published (a paced
        source does not sleep then)."""
        return self.suppress > 0

    def put_bytes(self, payload: bytes) -> None:
        """Publish already-encoded bytes unchanged (replay)."""
        self._pub.put(payload)

    def undeclare(self) -> None:
        self._pub.undeclare()


def raw_publisher(session: zenoh.Session, key: str, lossless: bool = True) -> zenoh.Publisher:
    """A plain Zenoh publisher for bytes that are already encoded (replay, ``pad topic pub``)."""
    return session.declare_publisher(
        key,
        congestion_control=zenoh.CongestionControl.BLOCK if lossless else zenoh.CongestionControl.DROP,
        reliability=zenoh.Reliability.RELIABLE if lossless else zenoh.Reliability.BEST_EFFORT,
        encoding=MSGPACK)
