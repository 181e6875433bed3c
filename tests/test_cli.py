"""The CLI as a user meets it: one-line errors with exit code 2, never a traceback."""
import json

import pytest

from .conftest import run_pad


def _one_line_error(r, *words):
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr + r.stdout
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("pad: error: "), r.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])


def test_missing_graph_file(tmp_path):
    _one_line_error(run_pad("up", str(tmp_path / "none.toml")), "none.toml", "cannot read")


@pytest.mark.parametrize("text, words", [
    ("[actors.x\n", ["g.toml", "line 1"]),
    ("[actors.x]\nkind = 'warpdrive'\n", ["g.toml:2", "[actors.x.kind]", "unknown actor 'warpdrive'"]),
    ("[actors.ticker]\nparams = { rate_hz = 'x' }\n", ["g.toml:2", "rate_hz", "expected a number"]),
])
def test_bad_graph_file(tmp_path, text, words):
    g = tmp_path / "g.toml"
    g.write_text(text)
    _one_line_error(run_pad("up", str(g)), *words)


def test_unknown_actor_and_bad_parameter():
    _one_line_error(run_pad("actor", "warpdrive"), "unknown actor 'warpdrive'", "known:")
    _one_line_error(run_pad("actor", "ticker", "--param", "rate_hz=fast"), "rate_hz", "a number")
    _one_line_error(run_pad("actor", "ticker", "--param", "colour=red"), "unknown parameter 'colour'")
    _one_line_error(run_pad("actor", "ticker", "--param", "rate_hz"), "KEY=VALUE")
    _one_line_error(run_pad("actor", "relay", "--param", "schema=pad.Nope"), "unknown schema 'pad.Nope'")


def test_bad_fault_injection_options_name_the_mistake(tmp_path):
    out = str(tmp_path / "d")
    _one_line_error(run_pad("demo", "--out", out, "--kill", "objects"), "ACTOR@SECONDS")
    _one_line_error(run_pad("demo", "--out", out, "--kill", "warpdrive@3"),
                    "no actor 'warpdrive'", "registrar")
    _one_line_error(run_pad("chaos", "kill", "--actors", "objects,nope", "--out", out),
                    "no actor 'nope'")


def test_missing_and_corrupt_rrd(tmp_path):
    _one_line_error(run_pad("rrd", "info", str(tmp_path / "no.rrd")), "no.rrd", "no such file")
    bad = tmp_path / "bad.rrd"
    bad.write_bytes(b"this is not a recording" * 10)
    _one_line_error(run_pad("rrd", "info", str(bad)), "bad.rrd", "not a readable .rrd")
    _one_line_error(run_pad("replay", str(bad)), "bad.rrd")
    _one_line_error(run_pad("rrd", "info", str(tmp_path)), "a folder, not a .rrd file")


def test_a_recording_cut_inside_a_message_is_read_up_to_its_last_whole_one(tmp_path, caplog):
    """A copy interrupted or a disk that filled mid-write: rerun's reader refuses the whole file;
    read_raw reads the messages before the cut, says how much it left out, and still refuses a
    file that holds none. A cut in the footer loses no message, and says so."""
    import logging

    from pad.recording import RecordingError, RrdWriter, read_raw, rrd_messages

    rrd = tmp_path / "full.rrd"
    w = RrdWriter(rrd)
    for i in range(600):
        w.add("pad/test/x", b"%05d" % i + bytes(200), i)
        if i % 100 == 99:
            w.flush()   # one message a flush
    w.close()
    full = read_raw(rrd)
    data = rrd.read_bytes()
    spans, footer = rrd_messages(rrd)
    assert footer and spans[-1][0] + 16 + spans[-1][2] < len(data)
    caplog.set_level(logging.WARNING, logger="pad.recording")
    cut = tmp_path / "cut.rrd"
    off, kind, length = spans[-1]      # the middle of the last data message
    cut.write_bytes(data[:off + 16 + length // 2])
    rows = read_raw(cut)
    assert 0 < len(rows) < len(full) and rows == full[:len(rows)]
    assert f"cut.rrd is cut short: read up to its last whole message ({off} of " in caplog.text
    caplog.clear()
    end = off + 16 + length            # the end marker, then the footer: cut in the footer
    cut.write_bytes(data[:end + 16 + (len(data) - end - 16) // 2])
    assert read_raw(cut) == full
    assert "its footer (the index after the last message) is cut; every message read" in caplog.text
    cut.write_bytes(data[:20])   # nothing whole in it
    with pytest.raises(RecordingError, match="not a readable .rrd"):
        read_raw(cut)


def test_schemas_reference_lists_keys_units_and_rates():
    r = run_pad("schemas")
    assert r.returncode == 0
    for words in ("pad/sensor/skeleton", "pad.SkeletonFrame", "20 Hz", "lbf", "float32[20×3]"):
        assert words in r.stdout


def test_readme_carries_the_current_schema_reference():
    """The README's reference is generated from the schemas; it must not drift."""
    from pad.cli import schema_reference
    from .conftest import ROOT
    readme = (ROOT / "README.md").read_text()
    assert schema_reference(markdown=True) in readme, \
        "README's key/schema reference is stale: paste `pad schemas --markdown`"


@pytest.mark.parametrize("args, option", [
    (("topic", "list", "--duration", "-1"), "--duration"),
    (("topic", "hz", "pad/test/tick", "--duration", "0"), "--duration"),
    (("topic", "pub", "pad/test/tick", "--schema", "pad.Tick", "--data", "{}", "--count", "-1"),
     "--count"),
    (("chaos", "kill", "--at", "5"), "--at"),
    (("actor", "ticker", "--inbox", "0"), "--inbox"),
    (("demo", "bus-check", "--frames", "0"), "--frames"),
    (("train", "--repeats", "0"), "--repeats"),
    (("eval", "breakfast", "--seed", "-1"), "--seed"),        # numpy refuses negative seeds
    (("bench", "sim", "--seed", "-1"), "--seed"),
    (("bench", "recognition", "--baseline-frames", "0"), "--baseline-frames"),
    (("bench", "bus", "--pings", "0"), "--pings"),
    (("replay", "x.rrd", "--wait-subscribers", "-5"), "--wait-subscribers"),
    # session 32's careless user: seeds numpy cannot take, counts typed as plain ints before
    (("eval", "fine", "--seed", "99999999999999999999"), "--seed"),
    (("execute", "x.json", "--seed", "4294967296"), "--seed"),
    (("eval", "objects", "--scenes", "0"), "--scenes"),
    (("eval", "breakfast-routine", "--seeds", "0"), "--seeds"),
    (("bench", "load", "--max", "0"), "--max"),
    # a fault asked twice: argparse would keep the last, dropping the first without a word
    (("demo", "--kill", "registrar@5", "--kill", "compiler@9"), "--kill given twice"),
    (("chaos", "sensors", "--silence", "glove=2", "--silence", "force=3"), "--silence given"),
    (("actor", "counter", "--name", ""), "--name: actor name ''"),   # (was the kind's name)
])
def test_bad_option_values_are_usage_errors_naming_the_option(args, option):
    r = run_pad(*args)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert option in r.stderr.strip().splitlines()[-1]


def test_wrong_kinds_of_input_name_the_mistake(tmp_path):
    _one_line_error(run_pad("actor", "ticker", "--params-json", "[1]"), "--params-json", "list")
    a_file = tmp_path / "a-file"
    a_file.write_text("x")
    _one_line_error(run_pad("demo", "--out", str(a_file)), "a-file is a file, not a folder")
    _one_line_error(run_pad("dataset", "generate", "--scenario", "fine", "--subjects", "fine:1",
                            "--out", str(a_file / "x")), "a-file is a file, not a folder")
    _one_line_error(run_pad("execute", str(a_file)), "a-file: not JSON")


def test_files_that_are_not_text_and_keys_zenoh_refuses_are_one_line_errors(tmp_path,
                                                                            endpoint):
    """Session 27's battery of a careless user's inputs, each once: a binary file given as a
    script, a graph or a model; an --out that cannot be made; key expressions zenoh refuses;
    an infinite duration; a message pub would send that no subscriber accepts."""
    garbage = tmp_path / "garbage"
    garbage.write_bytes(b"\xff\xfe\x00 not text")
    _one_line_error(run_pad("script", "show", str(garbage)), "garbage: not a text (JSON) file")
    _one_line_error(run_pad("script", "show", str(tmp_path)), "a folder, not a skill script")
    _one_line_error(run_pad("up", str(garbage)), "garbage: not a text (TOML) file")
    model = tmp_path / "model"
    model.mkdir()
    (model / "model.json").write_text("[1]")
    _one_line_error(run_pad("demo", "--model", str(model), "--out", str(tmp_path / "d")),
                    "model.json: a JSON object expected, got list")
    _one_line_error(run_pad("dataset", "generate", "--scenario", "fine", "--subjects", "fine:1",
                            "--out", "/proc/pad-x"), "--out /proc/pad-x: cannot make the folder")
    _one_line_error(run_pad("topic", "echo", "a//b", "--timeout", "1"), "zenoh: Invalid Key Expr")
    r = run_pad("topic", "echo", "a//b", "--timeout", "1")
    assert "/root/" not in r.stderr and ".rs:" not in r.stderr     # no Rust source paths
    _one_line_error(run_pad("topic", "pub", "pad/**", "--schema", "pad.Tick", "--data", "{}"),
                    "'pad/**' is a pattern")
    tick = '{"n": "x", "values": [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]}'
    _one_line_error(run_pad("topic", "pub", "pad/test/tick", "--schema", "pad.Tick", "--data",
                            tick), "field 'n'")
    _one_line_error(run_pad("topic", "pub", "pad/test/tick", "--schema", "pad.Tick", "--data",
                            "null"), "--data must be a JSON object")
    r = run_pad("topic", "list", "--duration", "inf")
    assert r.returncode == 2 and "Traceback" not in r.stderr and "finite" in r.stderr
    # checked before any work: counts of nothing, a file where the output folder goes, an
    # empty script, a folder as a picture's name
    _one_line_error(run_pad("dataset", "generate", "--scenario", "fine", "--subjects",
                            "random:0:1", "--out", str(tmp_path / "ds")), "N ≥ 1")
    _one_line_error(run_pad("train", "--out", str(garbage)), "is a file, not a folder")
    _one_line_error(run_pad("eval", "registration", "--out", str(garbage)),
                    "is a file, not a folder")
    empty = tmp_path / "empty.json"
    empty.write_text('{"format": "pad.SkillScript", "version": 1, "steps": []}')
    _one_line_error(run_pad("execute", str(empty)), "no steps to execute")
    _one_line_error(run_pad("sim", "separability", "--png", str(tmp_path)), "a folder")
    _one_line_error(run_pad("replay", str(garbage), "--speed", "nan"), "--speed")
    _one_line_error(run_pad("chaos", "kill", "--actors", ","), "no actor named")


def test_an_actor_that_cannot_start_says_why_in_one_line(tmp_path):
    """Its parameters name a file that is not there: one line, exit code 2 — not a traceback
    (after it is ready, a fault keeps its traceback for the developer)."""
    r = run_pad("actor", "actions", "--no-wait", "--param", f"model={tmp_path / 'none'}",
                timeout=120)
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr and "cannot start" in r.stderr and "none" in r.stderr


def test_demo_checks_its_options_before_it_touches_the_last_script(tmp_path, small_pad_model):
    out = tmp_path / "d"
    out.mkdir()
    last = out / "script.json"
    last.write_text("{}")
    model = str(small_pad_model)
    _one_line_error(run_pad("demo", "--out", str(out), "--model", model, "--faults", "bogus"),
                    "--faults")
    (out / "recording.rrd").write_bytes(b"not a recording" * 10)
    _one_line_error(run_pad("demo", "--replay", str(out / "recording.rrd"), "--out", str(out),
                            "--model", model), "choose another --out")
    _one_line_error(run_pad("demo", "--replay", str(out / "recording.rrd"), "--out",
                            str(tmp_path / "r"), "--model", model), "not a readable .rrd")
    broken = tmp_path / "broken-model"
    broken.mkdir()
    (broken / "model.json").write_text("{not json")
    _one_line_error(run_pad("demo", "--out", str(out), "--model", str(broken)), "--model",
                    "not JSON")
    assert last.read_text() == "{}"


def test_a_bad_letters_file_is_named(tmp_path):
    import numpy as np

    (tmp_path / "A.npz").write_bytes(b"junk" * 20)
    np.savez(tmp_path / "B.npz", y=np.zeros((2, 5, 2)))
    _one_line_error(run_pad("eval", "gmr", "--letters-path", str(tmp_path), "--letters", "A",
                            "--out", str(tmp_path / "o")), "A.npz", "not a readable .npz")
    _one_line_error(run_pad("eval", "gmr", "--letters-path", str(tmp_path), "--letters", "B",
                            "--out", str(tmp_path / "o")), "B.npz", "no array 'x'")
    np.savez(tmp_path / "C.npz", x=np.zeros((2, 5, 2)))
    _one_line_error(run_pad("eval", "gmr", "--letters-path", str(tmp_path), "--letters", "C",
                            "--components", "6", "--out", str(tmp_path / "o")),
                    "--components 6", "C.npz", "5 time steps")
    # the letters' options without the letters: before, silently only the reaching set
    for opt in (("--letters", "A"), ("--components", "4")):
        _one_line_error(run_pad("eval", "gmr", *opt, "--out", str(tmp_path / "o")),
                        f"{opt[0]} applies to the handwritten letters", "--letters-path")
    _one_line_error(run_pad("eval", "gmr", "--letters-path", str(tmp_path), "--letters", ",",
                            "--out", str(tmp_path / "o")), "no letter named")


def test_a_command_running_demos_stops_its_child_when_terminated(tmp_path):
    """``pad chaos`` and ``pad bench load`` run whole demos as children; SIGTERM must not leave
    one running (it would hold the bus's port for the next run)."""
    import os
    import signal
    import subprocess
    import sys
    import time

    pid_file = tmp_path / "child.pid"
    parent = subprocess.Popen([sys.executable, "-c", (
        "import subprocess; from pad.cli import _stop_children_on_sigterm; "
        "_stop_children_on_sigterm(); "
        f"subprocess.run(['bash', '-c', 'echo $$ > {pid_file}; exec sleep 60'])")])
    deadline = time.monotonic() + 30
    while not (pid_file.is_file() and pid_file.read_text().strip()):
        assert time.monotonic() < deadline and parent.poll() is None
        time.sleep(0.05)
    child = int(pid_file.read_text())
    parent.send_signal(signal.SIGTERM)
    assert parent.wait(20) == 128 + signal.SIGTERM
    try:
        os.kill(child, 0)
        alive = True
    except ProcessLookupError:
        alive = False
    assert not alive, "the child demo outlived its parent"


def test_running_a_graph_gives_back_the_callers_signal_handlers(monkeypatch):
    """run_graph stops its graph on Ctrl-C / SIGTERM while it runs, and restores the caller's
    handlers when it returns (or fails): `pad chaos` runs two graphs in one process."""
    import signal

    import pad.launcher
    from pad.cli import UserError, run_graph

    seen = {}

    class FakeLauncher:
        def __init__(self, graph, **kw):
            self.stopped = False

        def request_stop(self):
            self.stopped = True

        def run(self):
            seen["during"] = signal.getsignal(signal.SIGTERM)
            seen["during"]()                       # the handler stops this launcher
            seen["stopped"] = self.stopped
            if seen.get("fail"):
                raise pad.launcher.LaunchError("port busy")
            return {"actors": {}}

    def callers(*_):
        pass

    monkeypatch.setattr(pad.launcher, "Launcher", FakeLauncher)
    old = {s: signal.signal(s, callers) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        assert run_graph(object()) == {"actors": {}}
        assert seen["during"] is not callers and seen["stopped"]
        assert signal.getsignal(signal.SIGTERM) is callers
        assert signal.getsignal(signal.SIGINT) is callers
        seen["fail"] = True
        with pytest.raises(UserError, match="port busy"):
            run_graph(object())
        assert signal.getsignal(signal.SIGTERM) is callers
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def test_recognition_benchmark_scores_like_hmmlearn_over_alternating_rounds():
    """``pad bench recognition``: the stack and the per-window hmmlearn baseline score the same
    windows alike, and the figures are medians of the alternating rounds (timings not
    asserted: they are the benchmark's)."""
    import json

    r = run_pad("bench", "recognition", "--repeats", "1", "--frames", "300",
                "--baseline-frames", "100", "--rounds", "2", "--json", timeout=300)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert res["max_abs_loglik_difference"] < 1e-9
    assert res["rounds"] == 2 and len(res["speedup_per_round"]) == 2
    assert res["models"] == 10 and res["frames"] == 300 and res["baseline_frames"] == 100


def test_topic_commands_say_when_nothing_is_reachable(endpoint):
    """zenoh's peer mode opens on an endpoint nobody listens on: a wrong --connect would look
    like a quiet bus, so the topic commands say so (a warning; listening goes on)."""
    r = run_pad("topic", "list", "--duration", "0.5")
    assert r.returncode == 0 and "Traceback" not in r.stderr
    assert f"nothing reached at {endpoint}" in r.stderr


def test_a_replay_says_which_keys_nobody_hears(tmp_path, router, endpoint):
    """`pad replay` onto a bus where one of its two keys has a subscriber: a warning names the
    other (it is sent anyway), and --json lists it; with nobody on the bus at all, the warning
    is that nothing was reached."""
    from pad.bus import BusConfig, open_session
    from pad.recording import RrdWriter

    rrd = tmp_path / "two.rrd"
    w = RrdWriter(rrd)
    for i in range(3):
        for key in ("pad/test/heard", "pad/test/unheard"):
            w.add(key, b"tick %d" % i, i)   # (kept raw: a recording keeps what it cannot decode)
    w.close()
    s = open_session(BusConfig.for_actor())
    got = []
    sub = s.declare_subscriber("pad/test/heard", lambda sample: got.append(1))
    try:
        r = run_pad("replay", str(rrd), "--only", "pad/test/**", "--speed", "max",
                    "--wait-subscribers", "0.5", "--json")
    finally:
        sub.undeclare()
        s.close()
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    assert "no subscriber after 0.5 s for 1 of 2 keys (pad/test/unheard)" in r.stderr, r.stderr
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert res["sent"] == 6 and res["unheard_keys"] == ["pad/test/unheard"]
    router.close()
    r = run_pad("replay", str(rrd), "--only", "pad/test/**", "--speed", "max",
                "--wait-subscribers", "0", "--json")
    assert r.returncode == 0 and f"nothing reached at {endpoint}" in r.stderr, r.stderr
    assert "no subscriber" not in r.stderr   # (one warning, the one that says why)


def test_a_replay_cut_short_exits_130_and_a_looped_one_0(tmp_path, router):
    """Ctrl-C ends a finite job early (130: not everything was sent); a --loop replay runs until
    it is stopped, so stopping it is its normal end (0)."""
    import signal
    import subprocess
    import sys
    import time

    from pad.recording import RrdWriter

    rrd = tmp_path / "slow.rrd"
    w = RrdWriter(rrd)
    for i in range(30):
        w.add("pad/test/slow", b"%d" % i, i * 1_000_000_000)   # one a second
    w.close()
    for extra, code in (((), 130), (("--loop",), 0)):
        p = subprocess.Popen([sys.executable, "-m", "pad.cli", "replay", str(rrd), "--only",
                              "pad/test/**", "--wait-subscribers", "0", "--json", *extra],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        time.sleep(4)
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=30)
        assert p.returncode == code and "Traceback" not in err, (extra, p.returncode, err)
        res = json.loads(out.strip().splitlines()[-1])
        assert res["stopped"] and 0 < res["sent"] < 30, res
        assert ("stopped before the end" in out) == (code == 130)


def test_an_execution_cut_short_exits_130(tmp_path, monkeypatch, capsys):
    """`pad execute` stopped by Ctrl-C while the robot works: 130 (not 1, a step that failed),
    after the report of what it did."""
    import pad.cli as cli
    from pad.evals.execution import six_step_script
    from pad.recording import RrdWriter

    f = tmp_path / "six.json"
    six_step_script().write(f)

    def stopped_graph(graph, **kw):   # the graph as a Ctrl-C leaves it: stopped, nothing done
        RrdWriter(tmp_path / "x" / "recording.rrd").close()
        return {"stop_requested": True, "wall_s": 1.0}

    monkeypatch.setattr(cli, "run_graph", stopped_graph)
    assert cli.main(["execute", str(f), "--out", str(tmp_path / "x"), "--json"]) == 130
    out = capsys.readouterr().out
    words = " ".join(out.split())   # (rich wraps the long line)
    assert "0/6 steps done" in words and "stopped before the script's end" in words
    assert json.loads(out.strip().splitlines()[-1])["done"] == 0

    def stopped_early(graph, **kw):   # Ctrl-C before the recorder had made its file
        return {"stop_requested": True, "wall_s": 1.0}

    monkeypatch.setattr(cli, "run_graph", stopped_early)
    assert cli.main(["execute", str(f), "--out", str(tmp_path / "y")]) == 130
    assert "stopped before the recording began" in " ".join(capsys.readouterr().out.split())


def test_a_demo_cut_short_reports_what_it_got_to_and_exits_130(tmp_path, monkeypatch, capsys,
                                                                small_pad_model):
    """`pad demo` stopped by Ctrl-C once its recording has begun: the report of what it got to,
    no replay check (it is not the whole demonstration), "stopped" in --json, exit 130."""
    import pad.cli as cli
    from pad.recording import RrdWriter

    out = tmp_path / "d"

    def stopped_graph(graph, **kw):   # the graph as a Ctrl-C leaves it: stopped, a recording
        w = RrdWriter(out / "recording.rrd")
        w.add("pad/sensor/glove", b"a frame", 0)
        w.close()
        return {"stop_requested": True, "wall_s": 2.0, "memory_mb": 1.0, "cpu_s": 1.0,
                "launcher_cpu_s": 0.1, "actors": {"glove": {
                    "rejected": 0, "restarts": 0, "cpu_s": 1.0, "peak_rss_mb": 1.0,
                    "exit_code": 0, "blocked_s": 0.0}}}

    monkeypatch.setattr(cli, "run_graph", stopped_graph)
    code = cli.main(["demo", "--out", str(out), "--model", str(small_pad_model), "--json"])
    printed = capsys.readouterr().out
    assert code == 130
    assert "stopped (Ctrl-C / SIGTERM)" in " ".join(printed.split())
    res = json.loads(printed.strip().splitlines()[-1])
    assert res["stopped"] is True and res["ok"] is False and res["replay"]["identical"] is None


def test_a_session_that_reaches_nobody_says_so_once(endpoint, caplog):
    """An actor whose --connect names an endpoint nobody listens on: Zenoh retries silently (a
    client's open blocks), so open_session logs one warning naming the endpoint; one that
    reaches its router does not."""
    import logging
    import threading
    import time

    from pad.bus import BusConfig, open_session

    caplog.set_level(logging.WARNING, logger="pad.bus")
    peer = open_session(BusConfig.for_actor(), warn_after_s=0.2)
    time.sleep(0.6)
    peer.close()
    alone = [r.getMessage() for r in caplog.records]
    assert len(alone) == 1 and f"bus (peer) connecting to {endpoint}: nothing answered" in alone[0]

    caplog.clear()
    opened = []
    client = threading.Thread(target=lambda: opened.append(open_session(
        BusConfig("client", (endpoint,), ()), warn_after_s=0.2)), daemon=True)
    client.start()
    time.sleep(0.6)
    assert not opened   # still blocked in Zenoh's open …
    assert [r.getMessage() for r in caplog.records][0].startswith(
        f"bus (client) connecting to {endpoint}: nothing answered")
    r = open_session(BusConfig.for_router(listen=(endpoint,)))   # … until the router is up
    try:
        client.join(10)
        assert opened
        opened[0].close()
        caplog.clear()
        peer = open_session(BusConfig.for_actor(), warn_after_s=1.0)   # (its link takes a
        time.sleep(1.5)                                                 # moment under load)
        peer.close()
        assert not caplog.records
    finally:
        r.close()


def test_a_closed_pipe_ends_quietly_and_zenohs_refusal_is_one_line(monkeypatch, capsys):
    """`pad … | head`: the reader closing the pipe is exit 0, not a traceback — the handler for
    zenoh's errors (an Exception like BrokenPipeError) must not catch it first."""
    import io

    import zenoh

    import pad.cli as cli

    def closed(args):
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(cli, "cmd_schemas", closed)
    monkeypatch.setattr(cli.sys, "stderr", io.StringIO())
    assert cli.main(["schemas"]) == 0

    def refused(args):
        raise zenoh.ZError("Invalid Key Expr `a//b`: empty chunks at /root/x.rs:1.")

    monkeypatch.setattr(cli, "cmd_schemas", refused)
    err = io.StringIO()
    monkeypatch.setattr(cli.sys, "stderr", err)
    assert cli.main(["schemas"]) == 2
    assert err.getvalue() == "pad: error: zenoh: Invalid Key Expr `a//b`: empty chunks\n"


def test_session_32s_careless_inputs_are_one_line_errors_before_any_work(tmp_path, endpoint):
    """What a helper found still printing a traceback, running on, or accepted in session 32:
    each is refused in one line, before anything is trained or rendered."""
    import json

    a_file = tmp_path / "a-file"
    a_file.write_text("x")
    nomodel = ("--model", str(tmp_path / "no-model"), "--out", str(tmp_path / "d"))
    # rates so slow a sleep overflows; a duration too short for one reading
    _one_line_error(run_pad("replay", str(a_file), "--speed", "1e-300"), "--speed", "0.001")
    _one_line_error(run_pad("topic", "pub", "pad/control/estop", "--schema", "pad.EmergencyStop",
                            "--data", '{"reason": "x"}', "--rate", "1e-300"), "--rate")
    r = run_pad("topic", "hz", "pad/x", "--duration", "1e-300", "--json")
    assert r.returncode == 0 and json.loads(r.stdout.splitlines()[-1])["rate_hz"] == 0.0
    # a recording that is not one; a truncated model file
    _one_line_error(run_pad("replay", str(a_file)), "a-file: not a readable .rrd file")
    # the demo's options checked before it trains a missing model
    _one_line_error(run_pad("demo", *nomodel, "--faults", "drop=2"), "drop must be")
    _one_line_error(run_pad("demo", *nomodel, "--silence", "glove=nan"), "finite")
    _one_line_error(run_pad("demo", *nomodel, "--kill", "objects@nan"), "--kill")
    _one_line_error(run_pad("demo", "--model", str(a_file), "--out", str(tmp_path / "d")),
                    "not a folder")
    _one_line_error(run_pad("demo", "--replay", str(a_file), "--faults", "drop=0.1",
                            "--out", str(tmp_path / "d")), "a --replay has none")
    _one_line_error(run_pad("demo", "pad", "--pipeline", "table-lift"), "two pipelines")
    _one_line_error(run_pad("demo", "table-lift", "--faults", "drop=0.1"), "--faults applies")
    # subjects: the training subject, twice, none after the colon
    _one_line_error(run_pad("eval", "fine", "--test-subjects", "fine:1,2"), "training subject")
    _one_line_error(run_pad("eval", "fine", "--test-subjects", "fine:2,2"), "listed twice")
    _one_line_error(run_pad("eval", "breakfast", "--test-subjects", "breakfast:"), "no ids")
    # names and files checked before rendering
    _one_line_error(run_pad("sim", "reach", "--scenario", "foo"), "unknown scenario 'foo'")
    _one_line_error(run_pad("dataset", "generate", "--scenario", "fine", "--subjects", "fine:2",
                            "--out", ""), "--out is empty")
    _one_line_error(run_pad("sim", "layout", "--png", "/proc/pad-x.png"), "cannot write it")
    _one_line_error(run_pad("sim", "separability", "--subjects", "fine:1"), "test subject")
    # an endpoint mistyped: one line, no Rust paths, the right blame
    r = run_pad("router", "--connect", "garbage", "--listen", "tcp/127.0.0.1:17465")
    _one_line_error(r, "endpoint 'garbage'")
    assert ".rs" not in r.stderr and "Json5" not in r.stderr
    # NaN parameters; a pattern as an actor's output key; a key zenoh refuses
    _one_line_error(run_pad("actor", "ticker", "--param", "rate_hz=nan", "--no-wait"), "finite")
    for param, words in (("key=pad/**", "is a key pattern"), ("key=pad//x", "zenoh: Invalid")):
        r = run_pad("actor", "ticker", "--param", param, "--param", "count=1", "--no-wait",
                    "--connect", endpoint)
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
        assert "cannot start" in r.stderr and words in r.stderr, r.stderr
    # a bool array given a string
    _one_line_error(run_pad("topic", "pub", "pad/sensor/force", "--schema", "pad.ForceFrame",
                            "--data", '{"force": [0.1, 0.2, 0.3, 0.4], "valid": [1, 0, "x", 1]}'),
                    "true/false")


def test_object_confusion_files_of_unknown_objects_or_empty_rows_are_refused(tmp_path):
    from pad.evals.cli import load_object_context
    from pad.sims import catalog

    names = list(catalog.CATALOG)
    good = [[5.0 if i == j else 0.0 for j in range(len(names) + 1)] for i in range(len(names))]
    for classes, conf, words in ((["banana"] + names[1:], good, "not objects of the catalog"),
                                 (names, [[0.0] * (len(names) + 1)] * len(names), "all zero"),
                                 (names, [[-1.0] * (len(names) + 1)] * len(names), "negative")):
        f = tmp_path / "c.json"
        f.write_text(json.dumps({"classes": classes, "confusion": conf}))
        with pytest.raises(ValueError, match=words):
            load_object_context(str(f))
    f.write_text(json.dumps({"confusion": good}))
    with pytest.raises(ValueError, match="no field 'classes'.*--save-confusion"):
        load_object_context(str(f))
    f.write_text(json.dumps({"classes": names, "confusion": good}))
    assert load_object_context(str(f))[0].classes == names
