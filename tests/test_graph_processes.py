"""The runtime with real separate processes on loopback Zenoh (the acceptance tests of issue 2)."""
import json
import os
import signal
import subprocess
import sys
import threading
import time

import msgpack
import pytest
import numpy as np
import zenoh

from pad import schemas as S
from pad.bus import BusConfig, Publisher, keys, open_session
from pad.graph import parse_graph
from pad.recording import read_raw

from .conftest import ROOT, launch_in_thread, run_pad, wait_until as _wait


def _last_json(stdout: str) -> dict:
    return json.loads(stdout.strip().splitlines()[-1])


def _collect(session, key):
    got, lock = [], threading.Lock()

    def cb(sample):
        with lock:
            got.append((str(sample.key_expr), sample.payload.to_bytes()))

    return got, session.declare_subscriber(key, cb)


def test_10k_frames_arrive_in_order_are_recorded_and_replay_byte_identical(tmp_path, endpoint):
    rrd, report = tmp_path / "rec.rrd", tmp_path / "counter.json"
    graph = tmp_path / "g.toml"
    graph.write_text(f"""
[graph]
stop_when = ["ticker"]
drain_s = 0.5
[actors.recorder]
params = {{ out = "{rrd}" }}
[actors.counter]
params = {{ key = "pad/test/**", out = "{report}" }}
[actors.ticker]
params = {{ rate_hz = 0, count = 10000 }}
""")
    r = run_pad("up", str(graph), "--no-table", "--json", timeout=180)
    assert r.returncode == 0, r.stderr
    summary = _last_json(r.stdout)
    assert summary["actors"]["ticker"]["msgs_out"] == 10000
    # the graph's memory was sampled: three Python processes with zenoh are tens of MB each
    assert 3 * 20 < summary["memory_mb"] < 3 * 1000
    assert all(a["peak_rss_mb"] > 20 for a in summary["actors"].values())
    # … and their CPU time: every process used some (imports alone take tenths of a second)
    assert all(a["cpu_s"] > 0.05 for a in summary["actors"].values())
    actors_cpu = sum(a["cpu_s"] for a in summary["actors"].values())
    assert summary["launcher_cpu_s"] > 0   # its router carried the 10,000 ticks
    assert abs(actors_cpu + summary["launcher_cpu_s"] - summary["cpu_s"]) < 0.05

    # the subscriber in the launched graph lost nothing published after launch
    stats = json.loads(report.read_text())["streams"]["pad/test/tick ticker"]
    assert stats == {"received": 10000, "first_seq": 0, "last_seq": 9999, "gaps": 0,
                     "out_of_order": 0}

    rows = [x for x in read_raw(rrd) if x.key == "pad/test/tick"]
    assert [x.seq for x in rows] == list(range(10000))

    # replay onto a fresh subscriber: the same bytes in the same order
    router = subprocess.Popen([sys.executable, "-m", "pad.cli", "router", "--listen", endpoint])
    try:
        s = open_session(BusConfig.for_actor())
        got, sub = _collect(s, "pad/test/**")
        rp = run_pad("replay", str(rrd), "--speed", "max", "--only", "pad/test/**", "--json")
        assert rp.returncode == 0, rp.stderr
        assert _last_json(rp.stdout)["sent"] == 10000
        assert _wait(lambda: len(got) >= 10000, 20)
        sub.undeclare()
        s.close()
    finally:
        router.terminate()
        router.wait(10)
    assert got == [(x.key, x.payload) for x in rows]


_SLOW_START = """
import asyncio, sys, time
from pad.actors.runtime import serve
from pad.bus import BusConfig

async def run(node, cfg):
    if {graceful}:
        node.keep_stops_graceful()            # (the recorder's start: its file)
    print("starting", flush=True)
    t = time.monotonic()
    while time.monotonic() - t < {start_s}:   # a start that holds the loop (no await)
        sum(range(1000))
    print("started", flush=True)
    await node.ready()
    print("ready", flush=True)
    while not node.stopping:
        t = time.monotonic()
        while time.monotonic() - t < 0.5:      # work in slices, as the actors do
            sum(range(1000))
        await node.sleep(0)

sys.exit(asyncio.run(serve(run, None, name="slow", kind="slow", bus=BusConfig.for_actor(),
                           wait_for_start=False)))
"""


@pytest.mark.parametrize("start_s, graceful", [(60, False), (0.2, False), (3, True)])
def test_a_stop_during_a_long_start_ends_the_actor_at_once(router, start_s, graceful):
    """SIGTERM while an actor's start holds its event loop (the executor learning its skills):
    the loop's handler would run only once that computation returned, so until the actor is
    ready a stop ends it at once, exit 0; once ready, the stop is graceful (0). An
    actor that keeps its stops graceful (the recorder) finishes its start first."""
    p = subprocess.Popen([sys.executable, "-c", _SLOW_START.format(start_s=start_s,
                                                                    graceful=graceful)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        want = "starting" if start_s > 1 else "ready"
        while want not in p.stdout.readline():
            assert p.poll() is None, p.stderr.read()
        time.sleep(0.5)
        p.send_signal(signal.SIGTERM)
        p.wait(30)   # (its start alone would take 60 s: before, it ran to the end of it)
    finally:
        p.kill()
    err, out = p.stderr.read(), p.stdout.read()
    assert p.returncode == 0 and "Traceback" not in err, (p.returncode, err)
    assert ("started" in out) == graceful or start_s < 1, out


_BUSY_WHEN_READY = """
import asyncio, sys, time
from pad.actors.runtime import serve
from pad.bus import BusConfig

async def run(node, cfg):
    await node.ready()
    print("ready", flush=True)
    t = time.monotonic()
    while time.monotonic() - t < 60:   # one computation holding the loop (a scene's search),
        sum(range(1000))               # asking between its parts
        if node.stopping:
            print("heard the stop", flush=True)
            return

sys.exit(asyncio.run(serve(run, None, name="busy", kind="busy", bus=BusConfig.for_actor(),
                           wait_for_start=False)))
"""


def test_a_ready_actor_computing_with_its_loop_held_hears_a_stop_at_once(router):
    """After ``ready()`` a stop is graceful, and ``node.stopping`` says so at once, even while
    the actor's code computes without giving its loop a turn (the object recognizer's scene
    search asks between templates): the loop's own signal handler would have waited for the
    computation's end."""
    p = subprocess.Popen([sys.executable, "-c", _BUSY_WHEN_READY], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        while "ready" not in p.stdout.readline():
            assert p.poll() is None, p.stderr.read()
        time.sleep(0.5)
        p.send_signal(signal.SIGTERM)
        p.wait(30)    # (the computation alone would take 60 s)
    finally:
        p.kill()
    err, out = p.stderr.read(), p.stdout.read()
    assert p.returncode == 0 and "Traceback" not in err, (p.returncode, err)
    assert "heard the stop" in out, out


def test_an_actor_slow_to_stop_is_killed_and_not_counted_as_failed(monkeypatch):
    """An actor still busy STOP_GRACE_S after the stop's SIGTERM is killed; the summary says so
    (``killed_at_stop``) and does not count it as failed (`pad up`'s exit code, the demo's and
    the flood's "died")."""
    import pad.launcher as L

    launcher = L.Launcher(parse_graph("[actors.ticker]\n", "t.toml"), endpoint="tcp/127.0.0.1:9")
    child = launcher.children["ticker"]
    child.proc = subprocess.Popen([sys.executable, "-c", "import signal, time; signal.signal("
                                   "signal.SIGTERM, signal.SIG_IGN); print('up', flush=True); "
                                   "time.sleep(60)"], stdout=subprocess.PIPE, text=True)
    assert child.proc.stdout.readline().strip() == "up"
    monkeypatch.setattr(L, "STOP_GRACE_S", 0.5)
    launcher._stop_all()
    assert child.killed_at_stop and child.exit_code == -signal.SIGKILL
    summary = launcher.summary(1.0)
    assert summary["actors"]["ticker"]["killed_at_stop"] is True
    assert L.failed_actors(summary) == []
    child.killed_at_stop = False   # the same exit without the stop: a failure
    assert L.failed_actors(launcher.summary(1.0)) == ["ticker"]


def _launch(graph_text: str, endpoint: str):
    return launch_in_thread(parse_graph(graph_text, "test.toml"), endpoint)


def _kill_and_run_out(t, child, run_s: float) -> None:
    """kill -9 ``child``, wait for the launcher to restart it once, let the graph end."""
    os.kill(child.proc.pid, signal.SIGKILL)
    assert _wait(lambda: child.restarts == 1 and child.proc is not None, 30)
    t.join(run_s)
    assert not t.is_alive()


def test_sigkilled_actor_is_restarted_within_2_s(endpoint):
    launcher, t, out = _launch("""
[actors.ticker]
restart = "on-failure"
backoff_s = 0.1
params = { rate_hz = 50, count = 0 }
[actors.counter]
params = { key = "pad/test/**" }
""", endpoint)
    s = open_session(BusConfig.for_actor(connect=(endpoint,)))
    try:
        # the graph is up (every actor alive): a kill before that aborts the launch, by design
        # ("exited ... before it was ready"). A heartbeat is not enough: the node sends them from
        # its start, its pad/alive token only once ready (a kill in between failed once)
        assert _wait(lambda: launcher.started_at is not None and
                     launcher.children["ticker"].proc is not None and
                     launcher.children["ticker"].status is not None, 30)
        events = []
        tok = s.liveliness().declare_subscriber(
            keys.ALIVE.format(actor="ticker"),
            lambda smp: events.append((smp.kind, time.monotonic())), history=False)
        time.sleep(0.3)
        old_pid = launcher.children["ticker"].proc.pid
        t_kill = time.monotonic()
        os.kill(old_pid, signal.SIGKILL)
        # the restarted actor's token is the last PUT once the launcher holds a new process:
        # the subscriber may still be told of the old token late (a PUT the old process made
        # before the kill once passed for the restart, with the old pid still in place)
        child = launcher.children["ticker"]
        assert _wait(lambda: child.proc is not None and child.proc.pid != old_pid and any(
            k == zenoh.SampleKind.PUT and ts > t_kill for k, ts in events), 10)
        time.sleep(0.2)
        back = max(ts for k, ts in events if k == zenoh.SampleKind.PUT) - t_kill
        assert launcher.children["ticker"].restarts == 1
        assert back < 2.0, f"restarted after {back:.2f} s"
        tok.undeclare()
    finally:
        s.close()
        launcher.request_stop()
        t.join(30)
    assert out["summary"]["actors"]["ticker"]["restarts"] == 1


def test_actor_fed_10k_bad_messages_keeps_working_and_reports_each(endpoint):
    launcher, t, _ = _launch("""
[actors.relay]
params = { in_key = "pad/test/in", out_key = "pad/test/out" }
""", endpoint)
    s = open_session(BusConfig.for_actor(connect=(endpoint,)))
    try:
        echoed, sub_out = _collect(s, "pad/test/out")
        errors, sub_err = _collect(s, keys.ERROR.format(actor="relay"))
        assert _wait(lambda: launcher.children["relay"].status is not None, 30)
        good = Publisher(s, "pad/test/in", S.Tick, "tester")
        raw = s.declare_publisher("pad/test/in", congestion_control=zenoh.CongestionControl.BLOCK)
        time.sleep(0.5)
        rng = np.random.default_rng(1)
        valid = S.encode(S.Tick(n=0, values=np.zeros(16)), src="x", seq=0, t_src=0, t_pub=0)
        bad_kinds = [
            lambda i: rng.bytes(int(rng.integers(0, 300))),
            lambda i: valid[: int(rng.integers(0, len(valid)))],
            lambda i: S.encode(S.ForceFrame(force=np.zeros(4, np.float32), valid=np.ones(4, bool)),
                               src="x", seq=i, t_src=0, t_pub=0),
            lambda i: msgpack.packb({**msgpack.unpackb(valid), "v": 9}),
            lambda i: msgpack.packb({**msgpack.unpackb(valid), "values": {
                "dtype": "<f8", "shape": [16], "data": np.full(16, np.nan).tobytes()}}),
            lambda i: b"\x91" * 5000,
        ]
        sent_good = 0
        for i in range(10_000):
            raw.put(bad_kinds[i % len(bad_kinds)](i))
            if i % 100 == 0:
                good.put(S.Tick(n=sent_good, values=np.full(16, 1.0)))
                sent_good += 1
        assert _wait(lambda: len(echoed) >= sent_good and len(errors) >= 10_000, 60), \
            (len(echoed), len(errors))
        assert [S.decode(p)[1].n for _, p in echoed] == list(range(sent_good))
        last = S.decode(errors[-1][1])[1]
        assert last.count == 10_000
        assert _wait(lambda: launcher.children["relay"].status.rejected == 10_000, 5)
        sub_out.undeclare(), sub_err.undeclare()
    finally:
        s.close()
        launcher.request_stop()
        t.join(30)


def test_replace_token_mutes_the_live_publisher(endpoint):
    launcher, t, _ = _launch("""
[actors.ticker]
params = { rate_hz = 100, count = 0 }
""", endpoint)
    s = open_session(BusConfig.for_actor(connect=(endpoint,)))
    try:
        got, sub = _collect(s, "pad/test/tick")
        assert _wait(lambda: len(got) > 10, 30)
        token = s.liveliness().declare_token(keys.REPLACED.format(key="pad/test/tick"))
        time.sleep(0.5)
        n0 = len(got)
        time.sleep(1.0)
        assert len(got) == n0, "the live source kept publishing while replaced"
        assert _wait(lambda: launcher.children["ticker"].status.replaced > 50, 3)
        token.undeclare()
        assert _wait(lambda: len(got) > n0 + 10, 5), "the live source did not resume"
        sub.undeclare()
    finally:
        s.close()
        launcher.request_stop()
        t.join(30)


def _actor(kind: str, endpoint: str, *params: str) -> subprocess.Popen:
    args = [sys.executable, "-m", "pad.actors", kind, "--no-wait", "--connect", endpoint]
    for p in params:
        args += ["--param", p]
    return subprocess.Popen(args, stdin=subprocess.DEVNULL)


def _wait_alive(session, name: str, timeout: float = 30) -> None:
    ok = threading.Event()
    tok = session.liveliness().declare_subscriber(keys.ALIVE.format(actor=name),
                                                  lambda smp: ok.set(), history=True)
    assert ok.wait(timeout), f"{name} never came up"
    tok.undeclare()


def test_recorder_killed_with_sigkill_leaves_a_readable_file(tmp_path, router, endpoint):
    rrd = tmp_path / "killed.rrd"
    rec = _actor("recorder", endpoint, f"out={rrd}", "flush_s=0.2")
    try:
        _wait_alive(router, "recorder")
        pub = Publisher(router, "pad/test/tick", S.Tick, "t")
        time.sleep(0.3)
        for i in range(3000):
            pub.put(S.Tick(n=i, values=np.zeros(16)))
            if i % 100 == 0:
                time.sleep(0.01)
        time.sleep(1.0)  # > flush interval: everything sent is flushed
        rec.send_signal(signal.SIGKILL)
        rec.wait(10)
    finally:
        if rec.poll() is None:
            rec.kill()
    rows = [r for r in read_raw(rrd) if r.key == "pad/test/tick"]
    assert [r.seq for r in rows] == list(range(3000))


def _mixed_message(kind: int, i: int, rng) -> tuple[str, object]:
    if kind == 0:
        return "pad/sensor/skeleton", S.SkeletonFrame(
            joints=rng.standard_normal((20, 3)).astype(np.float32), tracked=np.ones(20, bool),
            arm_angles=np.zeros(8, np.float32))
    if kind == 1:
        return "pad/sensor/glove", S.GloveFrame(angles=np.zeros((3, 3), np.float32))
    if kind == 2:
        return "pad/sensor/force", S.ForceFrame(force=np.full(4, 0.5, np.float32),
                                                valid=np.ones(4, bool))
    return "pad/sensor/cloud", S.PointCloud(
        xyz=rng.random((3000, 3)).astype(np.float32), rgb=np.zeros((3000, 3), np.uint8),
        T_world_camera=np.eye(4), mode="scene", view=0)


def test_recorder_keeps_up_with_2000_msgs_of_mixed_traffic(tmp_path, router, endpoint):
    """3 s of 2,000 msg/s (skeleton, glove, force, 3000-point clouds): nothing lost."""
    rrd = tmp_path / "mixed.rrd"
    rec = _actor("recorder", endpoint, f"out={rrd}")
    rng = np.random.default_rng(0)
    sent: dict[str, int] = {}
    try:
        _wait_alive(router, "recorder")
        pubs = {}
        schedule = []
        for i in range(6000):  # per 1000: 100 skeleton, 450 glove, 449 force, 1 cloud
            k = i % 1000
            schedule.append(3 if k == 0 else 0 if k % 10 == 1 else 1 if k % 2 else 2)
        for kind in range(4):
            key, msg = _mixed_message(kind, 0, rng)
            pubs[kind] = Publisher(router, key, type(msg), "mix")
        msgs = {kind: _mixed_message(kind, 0, rng)[1] for kind in range(4)}
        time.sleep(0.3)
        t0 = time.monotonic()
        for i, kind in enumerate(schedule):
            pubs[kind].put(msgs[kind])
            sent[pubs[kind].key] = sent.get(pubs[kind].key, 0) + 1
            delay = t0 + (i + 1) / 2000 - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        rate = len(schedule) / (time.monotonic() - t0)
        time.sleep(1.0)
        rec.send_signal(signal.SIGTERM)
        assert rec.wait(20) == 0
    finally:
        if rec.poll() is None:
            rec.kill()
    assert rate > 1800, f"the test itself only managed {rate:.0f} msg/s"
    counts: dict[str, int] = {}
    for r in read_raw(rrd):
        counts[r.key] = counts.get(r.key, 0) + 1
    for key, n in sent.items():
        assert counts.get(key) == n, (key, counts.get(key), n)


def test_a_plain_zenoh_msgpack_script_is_a_live_sensor(router, endpoint):
    """The README's live sensor, run as an independent script, is accepted by PAD's decoder."""
    s = router
    got, sub = _collect(s, "pad/sensor/force")
    script = subprocess.run([sys.executable, str(ROOT / "examples" / "live_force_sensor.py"),
                             endpoint, "50"], capture_output=True, text=True, timeout=60)
    assert script.returncode == 0, script.stderr
    assert _wait(lambda: len(got) >= 50, 10)
    for key, payload in got:
        hdr, msg = S.decode(payload, key, (S.ForceFrame,))
        assert hdr.src == "my-flexiforce" and msg.force.shape == (4,)
    sub.undeclare()


def test_a_plain_script_is_the_skeleton_source_of_a_graph(shared_data, tmp_path, endpoint):
    """The independent example script (no PAD import) feeds a launched graph's counter."""
    report = tmp_path / "c.json"
    launcher, t, out = _launch(f"""
[actors.counter]
params = {{ key = "pad/sensor/**", out = "{report}" }}
""", endpoint)
    try:
        assert _wait(lambda: launcher.children["counter"].status is not None, 30)
        joints = shared_data / "utkinect" / "joints_s01_e01.txt"
        n = sum(1 for ln in joints.read_text().splitlines() if ln.strip())
        script = subprocess.run([sys.executable, str(ROOT / "examples" / "live_skeleton_source.py"),
                                 str(joints), endpoint, "200"], capture_output=True, text=True,
                                timeout=120)
        assert script.returncode == 0, script.stderr
        assert _wait(lambda: launcher.children["counter"].status.msgs_in >= n, 10)
    finally:
        launcher.request_stop()
        t.join(30)
    stats = json.loads(report.read_text())
    assert stats["rejected"] == 0
    assert stats["streams"]["pad/sensor/skeleton utkinect-file"]["received"] == n


def test_a_recorder_killed_mid_run_is_restarted_and_resumes_its_file(tmp_path, endpoint):
    """kill -9 of the recorder under the launcher (issue 8): the restarted recorder copies what
    its predecessor flushed into the file, fetches from the actors' caches what was published
    after that (while no recorder ran), and carries on — nothing is lost, nothing doubled."""
    rrd = tmp_path / "rec.rrd"
    launcher, t, out = _launch(f"""
[graph]
stop_when = ["ticker"]
drain_s = 0.5
[actors.recorder]
restart = "on-failure"
backoff_s = 0.1
params = {{ out = "{rrd}", flush_s = 0.2 }}
[actors.ticker]
params = {{ rate_hz = 200, count = 1600 }}
""", endpoint)
    try:
        rec = launcher.children["recorder"]
        assert _wait(lambda: rec.proc is not None and rec.status is not None
                     and rec.status.msgs_in > 400, 60)
        time.sleep(0.5)                        # > flush interval: what came so far is on disk
        flushed = [r.seq for r in read_raw(rrd) if r.key == "pad/test/tick"]
        t_kill = time.monotonic()
        _kill_and_run_out(t, rec, 90)
    finally:
        launcher.request_stop()
        t.join(30)
    assert out["summary"]["actors"]["recorder"]["restarts"] == 1
    seqs = [r.seq for r in read_raw(rrd) if r.key == "pad/test/tick"]
    assert seqs[:len(flushed)] == flushed and flushed[0] == 0     # the killed part, kept
    assert seqs == list(range(1600))      # and the rest, in order: the gap filled from the cache
    assert time.monotonic() - t_kill > 0.5   # (a restart takes time: ~100 ticks had no recorder)
    assert not rrd.with_suffix(".killed.rrd").exists()


def test_a_frozen_actor_is_reported_and_catches_up_when_resumed(tmp_path, endpoint):
    """SIGSTOP an actor mid-run (issue 8): the launcher reports it unresponsive, the graph waits
    for it (lossless keys block their publishers rather than drop), and after SIGCONT it is
    reported responsive again and has lost nothing."""
    report = tmp_path / "counter.json"
    launcher, t, out = _launch(f"""
[graph]
stop_when = ["ticker"]
drain_s = 0.5
unresponsive_s = 1.5
[actors.counter]
params = {{ key = "pad/test/**", out = "{report}" }}
[actors.ticker]
params = {{ rate_hz = 400, count = 3000 }}
""", endpoint)
    try:
        c = launcher.children["counter"]
        assert _wait(lambda: c.status is not None and c.status.msgs_in > 300, 60)
        os.kill(c.proc.pid, signal.SIGSTOP)
        t_stop = time.monotonic()
        assert _wait(lambda: c.unresponsive_since is not None, 10)
        noticed = time.monotonic() - t_stop
        time.sleep(2.0)
        os.kill(c.proc.pid, signal.SIGCONT)
        assert _wait(lambda: c.unresponsive_since is None and c.stalls, 10)
        t.join(90)
        assert not t.is_alive()
    finally:
        launcher.request_stop()
        t.join(30)
    assert noticed < 1.5 + 1.0
    summary = out["summary"]["actors"]["counter"]
    assert summary["restarts"] == 0 and len(summary["stalls_s"]) == 1
    assert 1.5 <= summary["stalls_s"][0] < 10
    got = json.loads(report.read_text())["streams"]
    (tick,) = [v for k, v in got.items() if k.startswith("pad/test/tick")]
    assert tick["received"] == 3000 and tick["gaps"] == 0 and tick["out_of_order"] == 0


def test_a_source_waits_for_another_actors_models(router, endpoint):
    """Node.wait_for_models: the demonstrator's gate on the Lazy Susan templates (4.3.1) — it
    returns only once the named actor has declared pad/models/<actor>, and at once for a token
    declared before the wait (liveliness history)."""
    import asyncio

    from actors.runtime import Node

    async def scenario():
        sa = open_session(BusConfig.for_actor(connect=(endpoint,)))
        sb = open_session(BusConfig.for_actor(connect=(endpoint,)))
        try:
            waiter = Node(sa, "waiter", "test", wait_for_start=False)
            learner = Node(sb, "learner", "test", wait_for_start=False)
            task = asyncio.ensure_future(waiter.wait_for_models(["learner"]))
            await asyncio.sleep(0.5)
            assert not task.done()                    # no models yet: still waiting
            learner.models_ready()
            assert await asyncio.wait_for(task, 5.0) is True
            # declared before the wait: found in the liveliness history
            assert await asyncio.wait_for(waiter.wait_for_models(["learner"]), 5.0) is True
            assert await waiter.wait_for_models([]) is True
            # stopped while waiting for an actor that never declares: False, not a hang
            later = asyncio.ensure_future(waiter.wait_for_models(["nobody"]))
            await asyncio.sleep(0.2)
            waiter.request_stop()
            assert await asyncio.wait_for(later, 5.0) is False
            learner.close()
            waiter.close()
        finally:
            sa.close()
            sb.close()

    asyncio.run(scenario())


@pytest.mark.parametrize("victim", ["counter", "relay", "ticker"])
def test_a_killed_actor_rebuilds_its_state_from_the_recording(tmp_path, endpoint, victim):
    """kill -9 mid-run (issue 8): the restarted actor asks the recorder for its history
    (bus.history), replays its inputs and regenerates its predecessor's outputs unpublished —
    the counter (state: what it counted) reports every tick, the relay's and the ticker's
    downstream sees every sequence number exactly once, and the recording holds no duplicate."""
    rrd, report = tmp_path / "rec.rrd", tmp_path / "counter.json"
    launcher, t, out = _launch(f"""
[graph]
stop_when = ["ticker"]
drain_s = 1.0
[actors.recorder]
params = {{ out = "{rrd}", flush_s = 0.2 }}
[actors.ticker]
backoff_s = 0.1
params = {{ rate_hz = 100, count = 600 }}
[actors.relay]
backoff_s = 0.1
params = {{ in_key = "pad/test/tick", out_key = "pad/test/echo" }}
[actors.counter]
backoff_s = 0.1
params = {{ key = "pad/test/**", out = "{report}" }}
""", endpoint)
    try:
        ticker = launcher.children["ticker"]
        assert _wait(lambda: ticker.status is not None and ticker.status.msgs_out > 200, 60)
        _kill_and_run_out(t, launcher.children[victim], 120)
    finally:
        launcher.request_stop()
        t.join(30)
    actors = out["summary"]["actors"]
    assert actors[victim]["restarts"] == 1
    assert sum(a["restarts"] for a in actors.values()) == 1
    streams = json.loads(report.read_text())["streams"]
    whole = {"received": 600, "first_seq": 0, "last_seq": 599, "gaps": 0, "out_of_order": 0}
    assert streams["pad/test/tick ticker"] == whole
    assert streams["pad/test/echo relay"] == whole
    rows = read_raw(rrd)
    for key in ("pad/test/tick", "pad/test/echo"):
        assert [r.seq for r in rows if r.key == key] == list(range(600)), key
    # the ticks' values are the same as a fault-free run's: the restarted ticker regenerated
    # its seeded stream rather than starting it over
    ticks = [S.decode(r.payload)[1] for r in rows if r.key == "pad/test/tick"]
    assert [m.n for m in ticks] == list(range(600))
    rng = np.random.default_rng(0)
    assert all(np.array_equal(m.values, rng.standard_normal(16)) for m in ticks)


def test_the_recorder_answers_a_gap_with_exactly_the_missing_messages(tmp_path, endpoint):
    """A subscriber that lost messages asks the recorder for one source's sequence range on one
    key (bus.history ``range``): it gets those, in order, the same bytes that were published."""
    from pad.bus import history as H

    rrd = tmp_path / "rec.rrd"
    launcher, t, _ = _launch(f"""
[actors.recorder]
params = {{ out = "{rrd}", flush_s = 0.2 }}
[actors.ticker]
params = {{ rate_hz = 0, count = 300 }}
""", endpoint)
    s = open_session(BusConfig.for_actor(connect=(endpoint,)))
    try:
        rec = launcher.children["recorder"]
        assert _wait(lambda: rec.status is not None and rec.status.msgs_in >= 300, 60)
        h = H.ask(s, "tester", [], 10.0, gap=("pad/test/tick", "ticker", 120, 129))
        none = H.ask(s, "tester", [], 10.0, gap=("pad/test/tick", "nobody", 0, 9))
    finally:
        s.close()
        launcher.request_stop()
        t.join(30)
    got = [S.decode(p)[0] for _k, p in h.rows]
    assert [(g.src, g.seq) for g in got] == [("ticker", n) for n in range(120, 130)]
    assert [p for _k, p in h.rows] == [r.payload for r in read_raw(rrd)
                                       if r.key == "pad/test/tick" and 120 <= r.seq <= 129]
    assert none is not None and none.rows == []


def test_a_restarts_output_is_recorded_once_when_its_predecessors_copy_comes_late(
        tmp_path, endpoint):
    """The race of a restart on a loaded machine, made to happen: the relay's predecessor
    published echoes 0–9, the recorder answers the restart's history (10 of its own), and only
    then do the predecessor's last echoes 10–12 arrive, beside the restart's 10–15. The file has
    each once (before: 10–12 twice). A source that counted from 0 again is recorded whole."""
    from pad.bus import history as H
    from pad.bus.session import raw_publisher

    rrd = tmp_path / "rec.rrd"
    launcher, t, _ = _launch(f"""
[actors.recorder]
params = {{ out = "{rrd}", flush_s = 0.2 }}
""", endpoint)
    s = open_session(BusConfig.for_actor(connect=(endpoint,)))
    echo = raw_publisher(s, "pad/test/echo")

    def put(src, seqs):
        for n in seqs:
            echo.put(S.encode(S.Tick(n=n, values=np.zeros(16)), src=src, seq=n, t_src=n + 1,
                              t_pub=time.time_ns()))

    try:
        assert _wait(lambda: launcher.started_at is not None, 60)
        assert _wait(lambda: echo.matching_status.matching, 30)   # the recorder hears this one
        rec = launcher.children["recorder"]
        put("relay", range(10))
        put("ticker", range(5))
        assert _wait(lambda: rec.status is not None and rec.status.msgs_in >= 15, 30)
        assert H.ask(s, "relay", [], 10.0).own == {"pad/test/echo": 10}
        assert H.ask(s, "ticker", [], 10.0).own == {"pad/test/echo": 5}
        put("relay", range(10, 13))   # the predecessor's last, late
        put("relay", range(10, 16))   # the restart's, numbered on from its history
        put("ticker", range(3))       # the ticker had no answer in time and counted from 0
        assert _wait(lambda: rec.status is not None and rec.status.msgs_in >= 15 + 12, 30)
    finally:
        s.close()
        launcher.request_stop()
        t.join(30)
    rows = [r for r in read_raw(rrd) if r.key == "pad/test/echo"]
    assert [r.seq for r in rows if S.read_header(r.payload).src == "relay"] == list(range(16))
    assert [r.seq for r in rows if S.read_header(r.payload).src == "ticker"] == [0, 1, 2, 3, 4,
                                                                                0, 1, 2]


def _children_of_launcher(pid: int) -> list[int]:
    """Pids of the actors started by launcher ``pid`` (their command line names it)."""
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            argv = open(f"/proc/{d}/cmdline", "rb").read().split(b"\0")
        except OSError:
            continue
        if b"--parent" in argv and argv[argv.index(b"--parent") + 1:][:1] == [str(pid).encode()]:
            out.append(int(d))
    return out


def test_actors_stop_when_their_launcher_is_killed_outright(tmp_path, endpoint):
    """SIGKILL gives the launcher no chance to stop its actors (each runs in a session of its
    own); they notice they were re-parented and stop by themselves."""
    graph = tmp_path / "g.toml"
    graph.write_text("""
[actors.ticker]
params = { rate_hz = 20, count = 100000 }
[actors.relay]
params = { in_key = "pad/test/tick", out_key = "pad/test/relayed" }
""")
    up = subprocess.Popen([sys.executable, "-m", "pad.cli", "up", str(graph), "--no-table"],
                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                          start_new_session=True)
    try:
        assert _wait(lambda: len(_children_of_launcher(up.pid)) == 2, 60), "actors not started"
        actors = _children_of_launcher(up.pid)
        os.kill(up.pid, signal.SIGKILL)
        up.wait(10)
        alive = lambda: [p for p in actors if os.path.exists(f"/proc/{p}")
                         and open(f"/proc/{p}/stat").read().split()[2] != "Z"]
        assert _wait(lambda: not alive(), 30), f"actors still running: {alive()}"
    finally:
        for p in _children_of_launcher(up.pid):
            os.kill(p, signal.SIGKILL)
