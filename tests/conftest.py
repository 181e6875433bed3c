import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SHARED_DATA = ROOT.parent / "shared" / "data"


def wait_until(pred, timeout, step=0.05) -> bool:
    """Poll ``pred`` every ``step`` s until it holds or ``timeout`` s have passed."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(step)
    return pred()


def launch_in_thread(graph, endpoint: str):
    """A launcher running ``graph`` in a thread: (launcher, thread, out) — ``out["summary"]``
    once it has ended."""
    from pad.launcher import Launcher

    launcher = Launcher(graph, endpoint=endpoint)
    out: dict = {}
    t = threading.Thread(target=lambda: out.setdefault("summary", launcher.run()), daemon=True)
    t.start()
    return launcher, t, out


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def endpoint(monkeypatch):
    """A private rendezvous endpoint per test, so graphs never meet across tests."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    monkeypatch.setenv("PAD_ENDPOINT", ep)
    return ep


def run_pad(*args: str, timeout: float = 120, env: dict | None = None, **kw) -> subprocess.CompletedProcess:
    """Run the `pad` CLI in a subprocess, as a user would. In a session of its own: a test that
    fails or times out while it runs kills the CLI *and* every actor it launched (killing the
    CLI alone left a timed-out demo's actors running)."""
    p = subprocess.Popen([sys.executable, "-m", "pad.cli", *args], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env={**os.environ, **(env or {})},
                         cwd=kw.get("cwd"), start_new_session=True)
    try:
        out, err = p.communicate(timeout=timeout)
    except BaseException:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        p.communicate()
        raise
    return subprocess.CompletedProcess(p.args, p.returncode, out, err)


@pytest.fixture(scope="session")
def small_pad_model(tmp_path_factory) -> Path:
    """The PAD action recognizer as `pad train --repeats 3` makes it, trained once for every
    test that needs one (the online recognizer's, the demo's end-to-end run, the routines
    evaluation; `pad demo`'s own decision to train is tested on its own). Its object recognizer
    is a stand-in that is right 19 times in 20 (the real one is measured by `pad eval
    objects`): the action side is what these tests check."""
    import json

    from pad.sims import catalog

    d = tmp_path_factory.mktemp("pad-model")
    names = list(catalog.CATALOG)
    n = len(names)
    conf = [[19.0 if i == j else 1 / (n - 1) for j in range(n)] for i in range(n)]
    (d / "objects.json").write_text(json.dumps({"classes": names, "confusion": conf}))
    r = run_pad("train", "--repeats", "3", "--seed", "0", "--objects", str(d / "objects.json"),
                "--out", str(d / "model"), timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    return d / "model"


@pytest.fixture
def shared_data():
    if not SHARED_DATA.is_dir():
        pytest.skip("../shared/data is absent (a fresh clone has no shared data)")
    return SHARED_DATA


@pytest.fixture
def router(endpoint):
    """A rendezvous (Zenoh router) for tests that run actors without `pad up`."""
    from pad.bus import BusConfig, open_session

    s = open_session(BusConfig.for_router(listen=(endpoint,)))
    yield s
    s.close()
