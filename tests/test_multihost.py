"""A graph spread over "hosts" (issue 8): network namespaces on this machine, each joined to the
launcher's host by its own virtual link and nothing else (no IP forwarding), so the only way
between them is the launcher's Zenoh router. Needs root and ``ip netns``; skipped otherwise."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time

import pytest

from pad.graph import parse_graph
from pad.recording import read_raw

from .conftest import launch_in_thread, wait_until as _wait

PORT = 7471


def _ip(*args: str, ns: str | None = None, check: bool = True) -> subprocess.CompletedProcess:
    cmd = (["ip", "netns", "exec", ns, "ip"] if ns else ["ip"]) + list(args)
    return subprocess.run(cmd, capture_output=True, text=True, check=check)


@pytest.fixture
def hosts():
    """Two "hosts" h1, h2: namespace pad-<pid>-hN at 10.79.N.2, its link to this host at
    10.79.N.1. Yields {name: (namespace, launcher address seen from it, link name)}."""
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("network namespaces need root and iproute2")
    made, out = [], {}
    try:
        for n in (1, 2):
            ns, link = f"pad-{os.getpid()}-h{n}", f"pad{os.getpid() % 10000}v{n}"
            r = subprocess.run(["ip", "netns", "add", ns], capture_output=True, text=True)
            if r.returncode:
                pytest.skip(f"cannot make a network namespace: {r.stderr.strip()}")
            made.append((ns, link))
            _ip("link", "add", link, "type", "veth", "peer", "name", "eth0", "netns", ns)
            _ip("addr", "add", f"10.79.{n}.1/24", "dev", link)
            _ip("link", "set", link, "up")
            _ip("addr", "add", f"10.79.{n}.2/24", "dev", "eth0", ns=ns)
            _ip("link", "set", "eth0", "up", ns=ns)
            _ip("link", "set", "lo", "up", ns=ns)
            out[f"h{n}"] = (ns, f"10.79.{n}.1", link)
        yield out
    finally:
        for ns, link in made:
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)
            subprocess.run(["ip", "link", "del", link], capture_output=True)


def _remote_actor(host, kind: str, *params: str) -> subprocess.Popen:
    ns, addr, _ = host
    cmd = ["ip", "netns", "exec", ns, sys.executable, "-m", "pad.actors", kind, "--name", kind,
           "--mode", "client", "--connect", f"tcp/{addr}:{PORT}"]
    for p in params:
        cmd += ["--param", p]
    return subprocess.Popen(cmd, stdin=subprocess.DEVNULL)


def test_a_graph_over_three_hosts_through_the_router_and_a_host_cut_off_and_back(hosts, tmp_path):
    """The source on h1, a counting witness on h2, the recorder with the launcher: every frame
    crosses the router; h1's link goes down for 3 s mid-run and comes back — the launcher
    reports the host's actor unresponsive, then responsive, and the frames sent meanwhile
    arrive once the link is back (TCP holds them; Zenoh's 10 s lease is not reached)."""
    rrd, report = tmp_path / "rec.rrd", tmp_path / "counter.json"
    g = parse_graph(f"""
[graph]
stop_when = ["ticker"]
drain_s = 1.0
unresponsive_s = 1.5
[actors.recorder]
params = {{ out = "{rrd}" }}
[actors.ticker]
remote = true
[actors.counter]
remote = true
""", "multihost.toml")
    launcher, t, out = launch_in_thread(g, f"tcp/0.0.0.0:{PORT}")
    counter = _remote_actor(hosts["h2"], "counter", f"out={report}")
    ticker = _remote_actor(hosts["h1"], "ticker", "count=3000", "rate_hz=300")
    try:
        tick = launcher.children["ticker"]
        assert _wait(lambda: tick.status is not None and tick.status.msgs_out > 900, 60)
        link = hosts["h1"][2]
        _ip("link", "set", link, "down")
        t_cut = time.monotonic()
        assert _wait(lambda: tick.unresponsive_since is not None, 10)
        noticed = time.monotonic() - t_cut
        time.sleep(max(0.0, 3.0 - noticed))
        _ip("link", "set", link, "up")
        assert _wait(lambda: tick.stalls, 20)
        assert ticker.wait(60) == 0
        counter.terminate()            # remote: stopped on its host, not by the launcher
        assert counter.wait(30) == 0
        t.join(60)
        assert not t.is_alive()
    finally:
        for p in (ticker, counter):
            if p.poll() is None:
                p.kill()
        launcher.request_stop()
        t.join(30)
    got = json.loads(report.read_text())["streams"]
    (seen,) = [v for k, v in got.items() if k.startswith("pad/test/tick")]
    assert seen["received"] == 3000 and seen["gaps"] == 0 and seen["out_of_order"] == 0
    recorded = [r.seq for r in read_raw(rrd) if r.key == "pad/test/tick"]
    assert recorded == list(range(3000))
    assert noticed < 1.5 + 1.5 and 2.5 < tick.stalls[0] < 15
    assert out["summary"]["actors"]["ticker"]["stalls_s"]


@pytest.mark.slow
def test_the_demo_spread_over_three_hosts_compiles_the_single_host_script(hosts, tmp_path):
    """``pad demo`` (seed 0, as fast as possible) on one host, then the same graph with the
    sensors on h1 and the action recognizer and registrar on h2, every message between them
    through the launcher's router: the skill script is byte-identical."""
    import dataclasses

    from pad.demo import _with_params, bundled_graph, sensor_params

    from .conftest import ROOT, run_pad

    one = tmp_path / "one"
    r = run_pad("demo", "--speed", "max", "--out", str(one), "--json", timeout=900, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    model = str(ROOT / "pad-out" / "models" / "pad-actions")
    spread = tmp_path / "spread"
    g = _with_params(bundled_graph("pad-demo"), recorder={"out": str(spread / "recording.rrd")},
                     demonstrator={"seed": 0, "subject": "fine:1", "speed": 0.0},
                     **sensor_params(0), rgbd={"seed": 0}, scanner={"seed": 0},
                     actions={"model": model}, compiler={"out": str(spread / "script.json")},
                     executor={"seed": 0}, objects={"seed": 0}, registrar={"seed": 0})
    where = {"kinect": "h1", "glove": "h1", "force": "h1", "markers": "h1",
             "actions": "h2", "registrar": "h2"}
    g = dataclasses.replace(g, actors=tuple(dataclasses.replace(a, remote=a.name in where)
                                            for a in g.actors))
    launcher, t, out = launch_in_thread(g, f"tcp/0.0.0.0:{PORT}")
    procs = []
    try:
        for a in g.actors:
            if a.remote:
                ns, addr, _ = hosts[where[a.name]]
                procs.append(subprocess.Popen(
                    ["ip", "netns", "exec", ns, sys.executable, "-m", "pad.actors", a.kind,
                     "--name", a.name, "--mode", "client", "--connect", f"tcp/{addr}:{PORT}",
                     "--params-json", json.dumps(a.params), "--linger"],
                    stdin=subprocess.DEVNULL, cwd=ROOT))
        t.join(600)
        assert not t.is_alive()
    finally:
        launcher.request_stop()
        t.join(30)
        for p in procs:
            p.terminate()
        for p in procs:
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                p.kill()
    assert (spread / "script.json").read_bytes() == (one / "script.json").read_bytes()
    assert all(a["exit_code"] in (0, -15, None) for a in out["summary"]["actors"].values())
