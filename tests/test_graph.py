"""Graph files: valid ones parse; mistakes name the file, the line and the key."""
import pytest

from pad.graph import GraphError, parse_graph

GOOD = """
[graph]
name = "g"
stop_when = ["src"]

[actors.src]
kind = "ticker"
params = { rate_hz = 10, count = 5 }

[actors.rec]
kind = "recorder"
restart = "always"
max_restarts = 2
"""


def test_good_graph_parses():
    g = parse_graph(GOOD, "g.toml")
    assert [a.name for a in g.actors] == ["src", "rec"]
    assert g.actors[0].params == {"rate_hz": 10, "count": 5}
    assert g.actors[1].restart == "always" and g.stop_when == ("src",)


@pytest.mark.parametrize("text, words", [
    ("[actors.x]\nkind = 'nope'\n", "g.toml:2: [actors.x.kind] unknown actor 'nope' (known: "),
    ("[actors.ticker]\nparams = { rat_hz = 3 }\n", "g.toml:2: [actors.ticker.rat_hz] actor 'ticker': unknown parameter 'rat_hz'"),
    ("[actors.ticker]\nparams = { rate_hz = 'fast' }\n", "g.toml:2: [actors.ticker.rate_hz] actor 'ticker': parameter 'rate_hz': expected a number"),
    ("[actors.ticker]\nparams = { rate_hz = -1 }\n", "rate_hz must be ≥ 0"),
    ("[actors.ticker]\nrestart = 'sometimes'\n", "g.toml:2: [actors.ticker.restart] 'sometimes' is not one of"),
    ("[graph]\nstop_when = ['x']\n[actors.ticker]\n", "g.toml:2: [graph.stop_when] names 'x'"),
    ("[graph]\nnmae = 'x'\n[actors.ticker]\n", "g.toml:2: [graph.nmae] unknown key"),
    ("[graph]\nname = 'x'\n", "the graph lists no actors"),
    ("[actors.ticker\n", "g.toml: "),
    ("[actors.'bad name']\nkind = 'ticker'\n", "becomes one key chunk"),
    # session 27: a NaN never ends a graph's drain, and the wrong types crashed the parser
    ("[graph]\ndrain_s = nan\n[actors.ticker]\n", "[graph.drain_s] must be a number ≥ 0, got nan"),
    ("[graph]\nunresponsive_s = inf\n[actors.ticker]\n", "[graph.unresponsive_s] must be"),
    ("[actors.ticker]\nbackoff_s = nan\n", "[actors.ticker.backoff_s] must be a number ≥ 0"),
    ("graph = 5\n[actors.ticker]\n", "[graph] must be a table"),
    ("[graph]\nstop_when = 'ticker'\n[actors.ticker]\n", "[graph.stop_when] must be a list"),
    ("[graph]\nfinish_ignores = [[1]]\n[actors.ticker]\n", "[graph.finish_ignores] must be"),
    ("[graph]\nname = 5\n[actors.ticker]\n", "[graph.name] must be a string, got 5"),
    ("[graph]\nendpoint = 5\n[actors.ticker]\n", "[graph.endpoint] must be a string"),
])
def test_mistakes_name_file_line_and_key(text, words):
    with pytest.raises(GraphError) as e:
        parse_graph(text, "g.toml")
    assert words in str(e.value)


def test_quiescence_needs_fresh_equal_heartbeats():
    """The launcher stops a graph only when nothing is in flight: an actor whose loop is blocked
    (computing) sends no heartbeats, so its last, equal-looking beats must not count."""
    from pad.launcher import Launcher

    g = parse_graph('[graph]\nstop_when = ["ticker"]\n[actors.ticker]\n[actors.counter]\n', "q.toml")
    la = Launcher(g, endpoint="tcp/127.0.0.1:1")
    la.children["ticker"].done = True
    c = la.children["counter"]
    now = 100.0
    c.beats = [(now - 1.2, 5, 5, 0), (now - 0.7, 5, 5, 0), (now - 0.2, 5, 5, 0)]
    assert la._quiescent(now)
    c.beats = [(now - 1.4, 5, 5, 0), (now - 0.9, 5, 5, 0)]          # stale: busy, no beats
    assert not la._quiescent(now)
    c.beats = [(now - 1.2, 5, 5, 0), (now - 0.7, 6, 5, 0), (now - 0.2, 6, 6, 0)]  # still moving
    assert not la._quiescent(now)
    c.beats = [(now - 0.7, 6, 6, 0), (now - 0.2, 6, 6, 3)]           # holds work back
    assert not la._quiescent(now)
    # a restart asking the recorder for its history looks idle but is not (bus.history)
    from pad import schemas as S

    c.beats = [(now - 1.2, 0, 0, 0), (now - 0.7, 0, 0, 0), (now - 0.2, 0, 0, 0)]
    c.status = S.Status(state="rebuilding", actor="counter", pid=1, uptime_s=2.0, msgs_in=0,
                        msgs_out=0, rejected=0, dropped=0, replaced=0, queue_depth=0,
                        queue_capacity=4096)
    assert la._busy(now) == ["counter (restarted: rebuilding its state)"]
    c.status = None
    assert la._quiescent(now)


def test_finish_ignores_leaves_named_actors_out_of_the_first_quiet_test():
    """A robot executing the script as it is compiled keeps its own counts moving; it must not
    hold back ``finished`` (which releases the recognizer's held frames), nor may a name that is
    not an actor of the graph pass."""
    from pad.launcher import Launcher

    text = ('[graph]\nstop_when = ["ticker"]\nfinish_ignores = ["counter"]\n'
            '[actors.ticker]\n[actors.counter]\n')
    g = parse_graph(text, "q.toml")
    assert g.finish_ignores == ("counter",)
    la = Launcher(g, endpoint="tcp/127.0.0.1:1")
    la.children["ticker"].done = True
    now = 100.0
    la.children["counter"].beats = [(now - 1.2, 5, 5, 0), (now - 0.7, 6, 5, 0), (now - 0.2, 7, 6, 0)]
    assert not la._quiescent(now)
    assert la._busy(now) == ["counter (messages still flowing)"]
    assert la._quiescent(now, ignore=g.finish_ignores)
    with pytest.raises(GraphError, match=r"\[graph.finish_ignores\] names 'nope'"):
        parse_graph(text.replace('["counter"]', '["nope"]'), "q.toml")


def test_process_memory_reads_this_process_and_a_gone_one():
    import os

    from pad.launcher import process_memory_kb

    hwm, pss = process_memory_kb(os.getpid())
    assert hwm > 10_000 and 0 < pss <= hwm + 1   # this interpreter with numpy: > 10 MB
    assert process_memory_kb(2 ** 22 + 12345) == (0, 0)   # above pid_max's default


def test_process_cpu_time_reads_this_process_and_a_gone_one():
    import os

    from pad.launcher import process_cpu_s

    t = os.times()
    assert abs(process_cpu_s(os.getpid()) - (t.user + t.system)) < 0.05
    assert process_cpu_s(2 ** 22 + 12345) is None


def _burner(seconds: float):
    """A process that uses ``seconds`` of CPU, then sleeps until it is stopped."""
    import subprocess
    import sys

    return subprocess.Popen([sys.executable, "-c", (
        "import time\nt = time.process_time()\nwhile time.process_time() - t < %r: pass\n"
        "print('burnt', flush=True)\ntime.sleep(60)" % seconds)], stdout=subprocess.PIPE,
        text=True)


def test_an_actors_cpu_time_counts_every_restart_and_the_time_until_the_stop():
    """The launcher's CPU figure per actor: sampled while it runs, kept when the process
    crashes and is restarted, and read once more just before the graph stops it."""
    from pad.launcher import Launcher

    g = parse_graph('[actors.ticker]\nrestart = "on-failure"\n', "q.toml")
    la = Launcher(g, endpoint="tcp/127.0.0.1:1")
    c = la.children["ticker"]
    c.proc = _burner(0.3)
    assert c.proc.stdout.readline().strip() == "burnt"
    la._sample_resources(100.0)
    first = c.cpu_s
    assert 0.3 <= first < 1.5                 # the burn and the interpreter's start
    c.proc.kill()
    c.proc.wait()
    la._check(c, 101.0)                        # the crash: a restart is scheduled
    assert c.proc is None and c.restarts == 1 and c.cpu_before_s == first and c.cpu_s == 0.0
    c.proc = _burner(0.2)                      # (the restart, without a bus to join)
    assert c.proc.stdout.readline().strip() == "burnt"
    la._stop_all()                             # not sampled since: the stop reads it
    assert c.proc.returncode == -15
    assert 0.2 <= c.cpu_s < 1.4
    summary = la.summary(2.0)
    assert summary["actors"]["ticker"]["cpu_s"] == round(first + c.cpu_s, 2)
    assert summary["cpu_s"] == round(first + c.cpu_s, 2)
