"""``pad up``: start a graph's actors as separate processes and keep them running.

1. Host the rendezvous: a Zenoh router session on the graph endpoint.
2. Start every actor as its own process (``python -m pad.actors KIND ...``).
3. Wait until every actor's liveliness token is up (each declares it after its subscriptions),
   then declare ``pad/control/started``: sources publish only from then on, so no subscriber
   misses the first messages.
4. Watch: restart a crashed actor by its policy (exponential backoff), show a status table from the
   heartbeats, and end on Ctrl-C or when the ``stop_when`` actors are done and the rest of the
   graph is quiescent (:meth:`Launcher._supervise`, :meth:`Launcher._quiescent`: nothing in
   flight, no actor busy, then ``pad/control/finished`` so held-back work is released, then
   quiet again); stop every child with SIGTERM (SIGKILL after a grace period).

An actor started by hand (``pad actor KIND --connect <endpoint>``) joins the same graph.
"""
from __future__ import annotations

import json
import logging
import dataclasses
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Callable

import zenoh

from pad import schemas as S
from pad.bus import BusConfig, Tokens, keys, open_session
from pad.bus.session import default_endpoint

from .graph import ActorSpec, Graph

log = logging.getLogger("pad.launcher")

STARTUP_TIMEOUT_S = 60.0
STOP_GRACE_S = 10.0
MAX_BACKOFF_S = 5.0
QUIESCE_TIMEOUT_S = 60.0
QUIET_WINDOW_S = 1.5   # [s] quiescent: every heartbeat of this window shows the same counts …
FRESH_S = 0.8          # [s] … and the last one is this recent (a busy actor's loop sends none)
BLOCKED_S = 60.0  # [s] a running actor without a heartbeat this long is reported as blocked
STABLE_S = 10.0   # [s] an actor that ran this long before crashing restarts with the first backoff
SAMPLE_EVERY_S = 1.0  # [s] the actors' memory and CPU time are sampled this often


class LaunchError(RuntimeError):
    """The graph could not be brought up (the text says which actor and why)."""


@dataclass
class Child:
    spec: ActorSpec
    proc: subprocess.Popen | None = None
    restarts: int = 0
    exit_code: int | None = None
    done: bool = False
    next_start: float | None = None
    crashed_at: float = 0.0
    started_at: float = 0.0
    backoff_n: int = 0      # restarts since the actor last ran stably (the backoff's exponent)
    restart_times: list[float] = field(default_factory=list)  # [s] crash detected → back up
    status: S.Status | None = None
    beats: list[tuple[float, int, int, int]] = field(default_factory=list)  # (t, in, out, queue)
    unresponsive_since: float | None = None   # [monotonic s] last heartbeat before a silence
    stalls: list[float] = field(default_factory=list)  # [s] silences it came back from
    progressed_at: float = 0.0   # [monotonic s] last heartbeat with changed message counts
    peak_rss_kb: int = 0         # the process's high-water resident set (VmHWM), last seen
    cpu_s: float = 0.0           # [s] user + system CPU of the running process, last seen
    cpu_before_s: float = 0.0    # [s] … and of its crashed predecessors (each as last seen)
    killed_at_stop: bool = False   # still running STOP_GRACE_S after the stop's SIGTERM: killed

    @property
    def cpu_total_s(self) -> float:
        """[s] The CPU this actor has used, every restart's process included."""
        return self.cpu_before_s + self.cpu_s


def actor_command(spec: ActorSpec, endpoint: str, wait_for_start: bool = True) -> list[str]:
    cmd = [sys.executable, "-m", "pad.actors", spec.kind, "--name", spec.name,
           "--connect", endpoint, "--params-json", json.dumps(spec.params), "--linger",
           "--parent", str(os.getpid())]
    return cmd if wait_for_start else cmd + ["--no-wait"]


class Launcher:
    def __init__(self, graph: Graph, *, endpoint: str | None = None,
                 on_update: Callable[["Launcher"], None] | None = None,
                 security: dict | None = None, actor_args: tuple[str, ...] = ()):
        self.graph = graph
        self.security = dict(security or {})   # BusConfig extra: TLS and ACL of its router
        self.actor_args = tuple(actor_args)    # appended to each actor's command (TLS files)
        self.endpoint = endpoint or graph.endpoint or default_endpoint()
        self.children = {s.name: Child(s) for s in graph.actors}
        self.on_update = on_update
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self.session: zenoh.Session | None = None
        self.peak_pss_kb = 0       # the graph's memory: the largest sum of the actors' PSS seen
        self._sampled_at = 0.0
        self.started_at: float | None = None   # [monotonic s] the sources' go
        self.cpu_s = 0.0   # [s] this process's own CPU while it ran the graph: its router, the
        #                    supervision, the status table (all its threads)

    @property
    def actors_cpu_s(self) -> float:
        """[s] The local actors' CPU so far, every restart's process included."""
        return sum(c.cpu_total_s for c in self.children.values())

    def _sample_resources(self, now: float) -> None:
        """Once a second: each local actor's high-water RSS and CPU time so far, and the sum of
        their proportional set sizes (shared library pages split between the processes sharing
        them, so the sum is what the graph occupies, not N copies of numpy)."""
        if now - self._sampled_at < SAMPLE_EVERY_S:
            return
        self._sampled_at = now
        total = 0
        for c in self.children.values():
            if c.proc is None or c.proc.poll() is not None:
                continue
            hwm, pss = process_memory_kb(c.proc.pid)
            c.peak_rss_kb = max(c.peak_rss_kb, hwm)
            total += pss
            self._sample_cpu(c)
        self.peak_pss_kb = max(self.peak_pss_kb, total)

    @staticmethod
    def _sample_cpu(c: Child) -> None:
        cpu = process_cpu_s(c.proc.pid)
        if cpu is not None:
            c.cpu_s = max(c.cpu_s, cpu)

    # --- processes -------------------------------------------------------------------------------
    def _spawn(self, child: Child) -> None:
        # PAD_RESTARTS tells an actor it is a restart (the recorder then resumes its file)
        # PAD_HISTORY: whether a recorder is there to rebuild a restart's state from (bus.history)
        history = any(s.kind == "recorder" for s in self.graph.actors)
        env = dict(os.environ, PYTHONUNBUFFERED="1", PAD_RESTARTS=str(child.restarts),
                   PAD_HISTORY="1" if history else "0")
        child.proc = subprocess.Popen([*actor_command(child.spec, self.endpoint),
                                       *self.actor_args], env=env,
                                      stdin=subprocess.DEVNULL, start_new_session=True)
        child.exit_code = None
        child.started_at = time.monotonic()
        child.status, child.beats = None, []   # a restart's heartbeats are its own

    def _on_status(self, sample: zenoh.Sample) -> None:
        try:
            hdr, st = S.decode(sample.payload.to_bytes(), str(sample.key_expr), (S.Status,))
        except S.SchemaError:
            return
        child = self.children.get(hdr.src)
        if child is not None:
            proc = child.proc
            if not child.spec.remote and (proc is None or proc.pid != st.pid):
                return   # a killed predecessor's heartbeat, still in flight
            child.status = st
            now = time.monotonic()
            if child.beats and child.beats[-1][1:3] != (st.msgs_in, st.msgs_out):
                child.progressed_at = now
            child.beats = child.beats[-8:] + [(now, st.msgs_in, st.msgs_out, st.queue_depth)]

    def request_stop(self) -> None:
        self._stop.set()

    def run(self) -> dict:
        """Bring the graph up, supervise it until it ends, and return a summary."""
        try:
            self.session = open_session(dataclasses.replace(
                BusConfig.for_router(listen=(self.endpoint,)), extra=self.security))
        except ConnectionError as e:
            taken = "in use" in str(e)   # the hint only where it is the likely cause
            raise LaunchError(f"{e}" + (f" — is another graph running on {self.endpoint}? "
                                        "Use --endpoint or set PAD_ENDPOINT." if taken else "")
                              ) from None
        status_sub = self.session.declare_subscriber(keys.STATUS_ALL, self._on_status)
        alive = Tokens(self.session, keys.ALIVE.format(actor=""))
        started_token = finished_token = None
        t0, cpu0 = time.monotonic(), time.process_time()
        try:
            for child in self.children.values():
                if not child.spec.remote:
                    self._spawn(child)
            remote = sorted(n for n, c in self.children.items() if c.spec.remote)
            if remote:
                log.info("waiting for the remote actors %s (start them on their hosts with "
                         "`pad actor KIND --name NAME --mode client --connect %s`)",
                         ", ".join(remote), self.endpoint)
            missing = set(self.children)
            deadline = time.monotonic() + STARTUP_TIMEOUT_S
            while missing and not self._stop.is_set():
                missing = alive.wait_for(set(self.children), 0.2)
                self._sample_resources(time.monotonic())
                for name, child in self.children.items():
                    code = child.proc.poll() if child.proc is not None else None
                    if code is not None and name in missing:
                        raise LaunchError(f"actor {name!r} ({child.spec.kind}) exited with code "
                                          f"{code} before it was ready")
                if time.monotonic() > deadline:
                    raise LaunchError(f"actors not ready after {STARTUP_TIMEOUT_S:.0f} s: "
                                      + ", ".join(sorted(missing)))
            if self._stop.is_set():
                return self.summary(time.monotonic() - t0)
            ready_s = time.monotonic() - t0
            started_token = self.session.liveliness().declare_token(keys.STARTED)
            self.started_at = time.monotonic()
            log.info("graph %s ready in %.2f s: %d actors", self.graph.name, ready_s,
                     len(self.children))
            finished_token = self._supervise()
        finally:
            self._stop_all()
            for token in (started_token, finished_token):
                if token is not None:
                    token.undeclare()
            alive.undeclare()
            status_sub.undeclare()
            self.session.close()
            self.cpu_s = time.process_time() - cpu0
        return self.summary(time.monotonic() - t0)

    def _supervise(self):
        """Watch until the graph ends; returns the ``finished`` token if it was declared.

        Ending takes two quiet phases: once the ``stop_when`` actors are done, wait ``drain_s``
        and for quiescence; then declare ``pad/control/finished`` — every actor holding work
        back (the action recognizer's frames waiting in its sensor-time merge, its open step)
        releases it — and wait for quiescence again, on heartbeats sent after the token."""
        stop_when = set(self.graph.stop_when)
        drain_deadline = finished = None
        while not self._stop.is_set():
            now = time.monotonic()
            for child in self.children.values():
                self._check(child, now)
            self._sample_resources(now)
            if self.on_update is not None:
                self.on_update(self)
            if stop_when and all(self.children[n].done for n in stop_when):
                if drain_deadline is None:
                    drain_deadline, done_at = now + self.graph.drain_s, now
                elif finished is None:
                    if now >= drain_deadline and self._quiescent(
                            now, ignore=self.graph.finish_ignores):
                        finished = self.session.liveliness().declare_token(keys.FINISHED)
                        finished_at = now
                    elif now > max(done_at, self._last_progress(self.graph.finish_ignores)
                                   ) + QUIESCE_TIMEOUT_S:   # stuck: release the held work anyway
                        log.warning("graph not quiescent and without progress for %.0f s after "
                                    "its sources finished (busy: %s); declaring finished anyway",
                                    QUIESCE_TIMEOUT_S,
                                    ", ".join(self._busy(now, ignore=self.graph.finish_ignores)))
                        finished = self.session.liveliness().declare_token(keys.FINISHED)
                        finished_at = now
                elif now >= finished_at + QUIET_WINDOW_S and self._quiescent(now, finished_at):
                    return finished
                elif now > max(finished_at, self._last_progress()) + QUIESCE_TIMEOUT_S:
                    log.warning("graph not quiescent and without progress for %.0f s after "
                                "it was told to finish (busy: %s); stopping anyway",
                                QUIESCE_TIMEOUT_S,
                                ", ".join(self._busy(now, finished_at)))
                    return finished
            if self.children and all(c.done for c in self.children.values()):
                return finished
            self._stop.wait(0.05)
        return finished

    def _last_progress(self, ignore: tuple[str, ...] = ()) -> float:
        """[monotonic s] The last heartbeat of any actor (but ``ignore``) whose message counts
        had changed since its previous one: an actor catching up (the object recognizer behind
        on a loaded machine) is progress, not a stuck graph, and the fallback waits for it."""
        return max((c.progressed_at for c in self.children.values()
                    if c.spec.name not in ignore), default=0.0)

    def _quiescent(self, now: float, since: float = 0.0, ignore: tuple[str, ...] = ()) -> bool:
        """Nothing in flight and no actor busy (see :meth:`_busy`), so stopping loses nothing."""
        return not self._busy(now, since, ignore)

    def _busy(self, now: float, since: float = 0.0, ignore: tuple[str, ...] = ()) -> list[str]:
        """The running actors (but those in ``ignore``) that are not quiet, each with why: quiet
        is when its heartbeats of the last :data:`QUIET_WINDOW_S` (at least two) show the same
        message counts and an empty inbox, and its last one is at most :data:`FRESH_S` old. The
        freshness matters: an actor computing (a registration, a scan) blocks its own loop and
        sends no heartbeat, so its older beats would look quiet."""
        busy = []
        for c in self.children.values():
            if c.spec.name in ignore:
                continue
            if c.done and (c.proc is None or c.proc.poll() is not None):
                continue   # exited
            if c.status is not None and c.status.state == "done" and c.status.queue_depth == 0:
                continue   # finished its work: a source that keeps its session open
            if c.status is not None and c.status.state == "rebuilding":
                busy.append(f"{c.spec.name} (restarted: rebuilding its state)")
                continue
            recent = [b for b in c.beats if b[0] > max(now - QUIET_WINDOW_S, since)]
            if len(recent) < 2 or now - recent[-1][0] > FRESH_S:
                busy.append(f"{c.spec.name} (no recent heartbeat: computing)")
            elif len({(i, o) for _, i, o, _ in recent}) != 1:
                busy.append(f"{c.spec.name} (messages still flowing)")
            elif any(q for *_, q in recent):
                busy.append(f"{c.spec.name} (inbox not empty)")
        return busy

    def _check(self, child: Child, now: float) -> None:
        if child.done:
            return
        if child.spec.remote:   # not ours to restart: only watched
            if child.status is not None and child.status.state in ("done", "stopped"):
                child.done = True
            else:
                self._watch_heartbeat(child, now)
            return
        if child.proc is None:
            if child.next_start is not None and now >= child.next_start:
                self._spawn(child)
                child.restart_times.append(now - child.crashed_at)
                log.warning("restarted %s (restart %d)", child.spec.name, child.restarts)
            return
        code = child.proc.poll()
        if code is None:
            if child.status is not None and child.status.state == "done":
                child.done = True   # finished; it keeps its session until the graph stops
            self._watch_heartbeat(child, now)
            return
        child.exit_code = code
        # the exited process is reaped: its CPU time counts as last sampled (short by at most
        # what it used in its last second)
        child.cpu_before_s, child.cpu_s = child.cpu_total_s, 0.0
        spec = child.spec
        wants = spec.restart == "always" or (spec.restart == "on-failure" and code != 0)
        if wants and child.restarts < spec.max_restarts:
            child.restarts += 1
            if now - child.started_at > STABLE_S:
                child.backoff_n = 0   # it had run stably: start the backoff afresh
            delay = min(spec.backoff_s * 2 ** child.backoff_n, MAX_BACKOFF_S)
            child.backoff_n += 1
            log.warning("actor %s exited with code %s; restarting in %.2f s", spec.name, code, delay)
            child.proc = None
            child.crashed_at = now
            child.next_start = now + delay
        else:
            if code != 0:
                log.error("actor %s exited with code %s; not restarting (%d restarts used)",
                          spec.name, code, child.restarts)
            child.done = True

    def _stop_all(self) -> None:
        live = [c for c in self.children.values() if c.proc is not None and c.proc.poll() is None]
        for c in live:   # the CPU time each used until the graph was told to stop
            self._sample_cpu(c)
        # done actors are lingering sources: they hold data other actors may still be reading,
        # so everything stops together
        for c in live:
            try:
                c.proc.send_signal(signal.SIGTERM)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + STOP_GRACE_S
        for c in live:
            try:
                c.proc.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                log.warning("actor %s still running %.0f s after SIGTERM (a computation holding "
                            "its loop?); killing it", c.spec.name, STOP_GRACE_S)
                c.killed_at_stop = True
                c.proc.kill()
                c.proc.wait()
        for c in self.children.values():
            if c.proc is not None and c.exit_code is None:
                c.exit_code = c.proc.returncode

    def _watch_heartbeat(self, child: Child, now: float) -> None:
        """A stopped actor (SIGSTOP) silent for the graph's ``unresponsive_s``, or a running one
        silent for :data:`BLOCKED_S` (one computation holding its loop), is reported
        unresponsive; its first heartbeat after that ends
        the stall, which is logged and kept for the summary. The actor is not restarted: a
        stopped process resumes where it was, and whatever it missed waits for it (lossless keys
        block their publishers rather than drop)."""
        if not child.beats:
            return
        last = child.beats[-1][0]
        if child.unresponsive_since is None:
            silent = now - last
            if silent <= self.graph.unresponsive_s:
                return
            # a stopped process is reported at once; a running one that sends no heartbeat is
            # computing with its loop held (a scene recognition, a scan) and only reported when
            # that goes on for BLOCKED_S
            remote = child.spec.remote    # another host's process: nothing to look at
            stopped = not remote and _process_state(child.proc.pid) == "T"
            if remote or stopped or silent > max(BLOCKED_S, self.graph.unresponsive_s):
                child.unresponsive_since = last
                log.warning("actor %s unresponsive: no heartbeat for %.1f s, %s",
                            child.spec.name, silent,
                            "remote (its host cut off, or the actor stopped or blocked)" if remote
                            else "stopped (SIGSTOP)" if stopped else "blocked in a computation")
        elif last > child.unresponsive_since:
            stall = last - child.unresponsive_since
            child.stalls.append(stall)
            child.unresponsive_since = None
            log.warning("actor %s responsive again after %.1f s", child.spec.name, stall)

    def summary(self, wall_s: float) -> dict:
        return {
            "graph": self.graph.name,
            "endpoint": self.endpoint,
            "wall_s": round(wall_s, 3),
            "stop_requested": self._stop.is_set(),   # Ctrl-C / SIGTERM, not the graph's end
            "memory_mb": round(self.peak_pss_kb / 1024, 1),
            # [s] user + system CPU of the local actors until they were told to stop, and of
            # the launcher itself (its router among it), which the total includes
            "cpu_s": round(self.actors_cpu_s + self.cpu_s, 2),
            "launcher_cpu_s": round(self.cpu_s, 2),
            "actors": {
                name: {"kind": c.spec.kind, "exit_code": c.exit_code, "restarts": c.restarts,
                       "restart_s": [round(t, 3) for t in c.restart_times],
                       "msgs_in": c.status.msgs_in if c.status else None,
                       "msgs_out": c.status.msgs_out if c.status else None,
                       "rejected": c.status.rejected if c.status else None,
                       "dropped": c.status.dropped if c.status else None,
                       "stalls_s": [round(x, 2) for x in c.stalls],
                       "peak_rss_mb": round(c.peak_rss_kb / 1024, 1),
                       "cpu_s": None if c.spec.remote else round(c.cpu_total_s, 2),
                       "unresponsive": c.unresponsive_since is not None,
                       "killed_at_stop": c.killed_at_stop,
                       # a restart's state rebuild from the recorder's history (bus.history)
                       "rebuilt_s": _figure(c.status, "rebuilt_s"),
                       "caught_up_s": _figure(c.status, "caught_up_s"),
                       "blocked_s": _figure(c.status, "blocked_s")}
                for name, c in self.children.items()},
        }


def failed_actors(summary: dict) -> list[str]:
    """The actors of a launcher's summary that failed: exited with an error or died of a signal
    other than the stop's SIGTERM (one killed for outlasting the stop's grace period was slow to
    stop, not failed: ``killed_at_stop``, and the launcher's warning)."""
    return sorted(n for n, a in summary["actors"].items()
                  if a["exit_code"] not in (0, -15, None) and not a.get("killed_at_stop"))


def _figure(status: S.Status | None, name: str) -> float | None:
    v = getattr(status, name, -1.0) if status is not None else -1.0
    return None if v < 0 else round(v, 2)


def process_memory_kb(pid: int) -> tuple[int, int]:
    """(high-water RSS, current PSS) [kB] of a process, from /proc (Linux); (0, 0) if it is gone
    or the kernel does not say."""
    hwm = pss = 0
    try:
        with open(f"/proc/{pid}/status") as f:
            hwm = next((int(ln.split()[1]) for ln in f if ln.startswith("VmHWM:")), 0)
        with open(f"/proc/{pid}/smaps_rollup") as f:
            pss = next((int(ln.split()[1]) for ln in f if ln.startswith("Pss:")), 0)
    except (OSError, ValueError, IndexError):
        pass
    return hwm, pss


_TICKS_PER_S = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def process_cpu_s(pid: int) -> float | None:
    """[s] The user + system CPU time a process has used, all its threads included (utime and
    stime of /proc/PID/stat, Linux); None if it is gone or the kernel does not say."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / _TICKS_PER_S   # fields 14 and 15
    except (OSError, IndexError, ValueError):
        return None


def _process_state(pid: int) -> str:
    """The kernel's one-letter state of a process (R, S, T = stopped, …); '' if unknown."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return ""


def status_table(launcher: Launcher):
    """A rich Table of the graph's actors, from their heartbeats."""
    from rich.table import Table

    t = Table(title=f"graph {launcher.graph.name} on {launcher.endpoint}", expand=False,
              caption=f"graph memory (PSS summed): {launcher.peak_pss_kb / 1024:.0f} MB at peak; "
                      f"the actors' CPU: {launcher.actors_cpu_s:.0f} s")
    for col in ("actor", "kind", "pid", "state", "in", "out", "rejected", "dropped", "queue",
                "restarts", "peak RSS MB", "CPU s"):
        t.add_column(col, justify="right" if col not in ("actor", "kind", "state") else "left")
    for name, c in launcher.children.items():
        st = c.status
        state = ("done" if c.done and c.exit_code == 0 else f"exit {c.exit_code}" if c.done
                 else (st.state if st else "waiting") + " (remote)" if c.spec.remote
                 else "restarting" if c.proc is None
                 else "unresponsive" if c.unresponsive_since is not None
                 else st.state if st else "starting")
        t.add_row(name, c.spec.kind, str(c.proc.pid if c.proc else "-"), state,
                  *(str(getattr(st, f)) if st else "-" for f in ("msgs_in", "msgs_out", "rejected",
                                                                  "dropped")),
                  f"{st.queue_depth}/{st.queue_capacity}" if st else "-", str(c.restarts),
                  f"{c.peak_rss_kb / 1024:.0f}" if c.peak_rss_kb else "-",
                  f"{c.cpu_total_s:.1f}" if c.cpu_total_s else "-")
    return t
