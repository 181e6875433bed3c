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
