"""Multi-host security (issue 8): mutual TLS with certificates made here, and the router's access
control — only the named actors may publish on the command keys. The witness is the simulated
Baxter: a script step from an unauthorised certificate never reaches it and the robot does not
move; the same step from the compiler's certificate makes it act. Needs ``openssl``."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import threading
import time

import pytest
import zenoh

from pad import schemas as S
from pad.bus import BusConfig, Publisher, open_session
from pad.bus.security import tls_settings

PORT = 7482
EP = f"tls/127.0.0.1:{PORT}"


def _openssl(*args: str) -> None:
    subprocess.run(["openssl", *args], check=True, capture_output=True)


def _cert(folder, name: str, ca: str = "ca") -> tuple[str, str]:
    key, csr, pem, ext = (str(folder / f"{name}.{x}") for x in ("key", "csr", "pem", "ext"))
    (folder / f"{name}.ext").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n"
                                        "extendedKeyUsage=serverAuth,clientAuth\n"
                                        "basicConstraints=CA:FALSE\n")
    _openssl("req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes", "-keyout",
             key, "-out", csr, "-subj", f"/CN={name}")
    _openssl("x509", "-req", "-in", csr, "-CA", str(folder / f"{ca}.pem"), "-CAkey",
             str(folder / f"{ca}.key"), "-CAcreateserial", "-out", pem, "-days", "2",
             "-extfile", ext)
    return pem, key


@pytest.fixture(scope="module")
def pki(tmp_path_factory):
    """A CA and certificates for the router, the compiler, the executor, a witness and an
    intruder; and a stranger whose certificate another CA signed."""
    if shutil.which("openssl") is None:
        pytest.skip("openssl is needed to make the test's certificates")
    d = tmp_path_factory.mktemp("pki")
    for ca in ("ca", "other-ca"):
        _openssl("req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256",
                 "-nodes", "-keyout", str(d / f"{ca}.key"), "-out", str(d / f"{ca}.pem"),
                 "-days", "2", "-subj", f"/CN=pad {ca}")
    out = {n: _cert(d, n) for n in ("router", "compiler", "executor", "witness", "intruder")}
    out["stranger"] = _cert(d, "stranger", ca="other-ca")
    out["ca"] = str(d / "ca.pem")
    return out


def _tls(pki, name: str) -> dict:
    return tls_settings(pki["ca"], *pki[name])


def _client(pki, name: str):
    return open_session(BusConfig("client", (EP,), (), extra=_tls(pki, name)))


def _pad(pki, name: str, *args: str) -> list[str]:
    pem, key = pki[name]
    return [sys.executable, "-m", "pad.cli", *args, "--tls-ca", pki["ca"], "--tls-cert", pem,
            "--tls-key", key]


def _refused(extra: dict) -> bool:
    """True when a client with these TLS settings cannot open a session to the router."""
    conf = BusConfig("client", (EP,), (), extra=extra).to_zenoh()
    conf.insert_json5("connect/timeout_ms", "3000")
    conf.insert_json5("connect/exit_on_failure", "true")
    try:
        zenoh.open(conf).close()
    except Exception:   # zenoh raises a plain ZError on a failed open
        return True
    return False


def test_only_the_compilers_certificate_moves_the_robot(pki):
    from pad.core.script import SkillStep
    from pad.sims.robot_tasks import seated_pose

    router = subprocess.Popen(_pad(pki, "router", "router", "--listen", EP,
                                   "--trusted", "compiler,executor"), stdin=subprocess.DEVNULL)
    executor = None
    witness = None
    try:
        time.sleep(1.5)
        # no certificate, or one from another CA: the link is refused
        ca_only = {k: v for k, v in _tls(pki, "witness").items() if k.endswith("root_ca_certificate")}
        assert _refused(ca_only)
        assert _refused(_tls(pki, "stranger"))
        executor = subprocess.Popen(_pad(pki, "executor", "actor", "executor", "--mode", "client",
                                         "--connect", EP, "--no-wait") + ["--param",
                                                                          "tracker=internal"],
                                    stdin=subprocess.DEVNULL)
        witness = _client(pki, "witness")
        seen, status = [], {}
        lock = threading.Lock()

        def on_progress(sample):
            with lock:
                seen.append(str(sample.key_expr))

        def on_status(sample):
            _, st = S.decode(sample.payload.to_bytes())
            with lock:
                status["executor"] = st

        steps = []
        subs = [witness.declare_subscriber("pad/robot/progress", on_progress),
                witness.declare_subscriber("pad/status/executor", on_status),
                witness.declare_subscriber("pad/script/step", lambda smp: steps.append(1))]
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and status.get("executor") is None:
            time.sleep(0.2)
        assert status.get("executor") is not None, "the executor never came up"
        time.sleep(1.0)
        step = SkillStep(0, "inserting", None, "bolt", "red board",
                         seated_pose("bolt", "inserting"))
        msg = S.ScriptStep(index=0, step_json=json.dumps(step.to_dict()), ok=True)
        intruder = _client(pki, "intruder")
        try:
            pub = Publisher(intruder, "pad/script/step", S.ScriptStep, "compiler")
            for _ in range(3):
                pub.put(msg)
                time.sleep(0.2)
            time.sleep(4.0)
        finally:
            intruder.close()
        with lock:
            assert seen == [] and status["executor"].msgs_in == 0, "the intruder moved the robot"
            assert steps == []   # the router dropped it: no subscriber anywhere had it
        compiler = _client(pki, "compiler")
        try:
            Publisher(compiler, "pad/script/step", S.ScriptStep, "compiler").put(msg)
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline and not seen:
                time.sleep(0.2)
        finally:
            compiler.close()
        # the executor's heartbeat comes once a second: the one after the step says it came in
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and status["executor"].msgs_in < 1:
            time.sleep(0.2)
        with lock:
            assert seen, "the compiler's step never reached the robot"
            assert status["executor"].msgs_in >= 1 and steps == [1]
        for s in subs:
            s.undeclare()
    finally:
        if witness is not None:
            witness.close()
        for p in (executor, router):
            if p is not None:
                p.terminate()
                try:
                    p.wait(20)
                except subprocess.TimeoutExpired:
                    p.kill()


def test_pad_up_runs_a_graph_over_mutual_tls(pki, tmp_path):
    """`pad up --endpoint tls/… --tls-ca --tls-cert --tls-key`: the launcher's router takes only
    TLS links, every actor it starts gets the same certificate, and the graph runs as over tcp
    (that a router refuses a link without a certificate of the CA is the test above)."""
    from tests.conftest import free_port

    ep = f"tls/127.0.0.1:{free_port()}"
    report = tmp_path / "counter.json"
    graph = tmp_path / "g.toml"
    graph.write_text(f"""
[graph]
stop_when = ["ticker"]
drain_s = 0.5
[actors.counter]
params = {{ key = "pad/test/**", out = "{report}" }}
[actors.ticker]
params = {{ rate_hz = 200, count = 400 }}
""")
    pem, key = pki["router"]
    r = subprocess.run([sys.executable, "-m", "pad.cli", "up", str(graph), "--endpoint", ep,
                        "--no-table", "--json", "--tls-ca", pki["ca"], "--tls-cert", pem,
                        "--tls-key", key, "--trusted", "compiler"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    stats = json.loads(report.read_text())["streams"]["pad/test/tick ticker"]
    assert stats["received"] == 400 and stats["gaps"] == 0
    # half the TLS flags: a one-line error, no traceback
    bad = subprocess.run([sys.executable, "-m", "pad.cli", "up", str(graph), "--endpoint", ep,
                          "--tls-ca", pki["ca"]], capture_output=True, text=True, timeout=60)
    assert bad.returncode != 0 and "go together" in bad.stderr and "Traceback" not in bad.stderr
    # all three on a tcp/ endpoint: Zenoh would ignore them and the link would be plain
    for cmd in (["up", str(graph), "--endpoint", "tcp/127.0.0.1:7999"],
                ["router", "--listen", "tcp/127.0.0.1:7999"],
                ["actor", "counter", "--connect", "tcp/127.0.0.1:7999"],
                ["topic", "list", "--connect", "tcp/127.0.0.1:7999"]):
        bad = subprocess.run(_pad(pki, "router", *cmd), capture_output=True, text=True,
                             timeout=60)
        assert bad.returncode == 2 and "Traceback" not in bad.stderr, (cmd, bad.stderr)
        assert "secure tls/ links only, and tcp/127.0.0.1:7999 has none" in bad.stderr, bad.stderr
