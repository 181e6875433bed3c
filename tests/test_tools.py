"""`pad topic ...` and `pad demo` end to end, as a user runs them."""
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from pad import schemas as S


from .conftest import run_pad


def test_topic_pub_echo_list_and_hz(router, endpoint):
    echo = subprocess.Popen([sys.executable, "-m", "pad.cli", "topic", "echo", "pad/sensor/force",
                             "--count", "4", "--timeout", "60"], stdout=subprocess.PIPE, text=True)
    time.sleep(2.0)
    r = run_pad("topic", "pub", "pad/sensor/force", "--schema", "pad.ForceFrame", "--count", "3",
                "--data", '{"force": [0.1, 0.2, 0.3, 0.4], "valid": [true, true, true, false]}')
    assert r.returncode == 0, r.stderr
    # a well-formed message of another schema on the key: echo rejects it, naming the key's
    router.put("pad/sensor/force", S.encode(S.Tick(n=0, values=np.zeros(16)), src="wrong",
                                            seq=0, t_src=1, t_pub=1))
    out, _ = echo.communicate(timeout=60)
    lines = [ln for ln in out.splitlines() if ln.startswith("pad/sensor/force")]
    assert len(lines) == 4 and "pad.ForceFrame v1 src=cli seq=0" in lines[0]
    assert "REJECTED" in lines[3] and "this key carries pad.ForceFrame" in lines[3]
    wrong = run_pad("topic", "pub", "pad/sensor/force", "--schema", "pad.Tick",
                    "--data", '{"n": 0, "values": [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]}')
    assert wrong.returncode == 2 and "carries pad.ForceFrame, not pad.Tick" in wrong.stderr

    bad = run_pad("topic", "pub", "pad/sensor/force", "--schema", "pad.ForceFrame",
                  "--data", '{"force": [2, 0, 0, 0], "valid": [true, true, true, true]}')
    assert bad.returncode == 2 and "maximum" in bad.stderr and "Traceback" not in bad.stderr

    ticker = subprocess.Popen([sys.executable, "-m", "pad.actors", "ticker", "--no-wait",
                               "--param", "rate_hz=50", "--param", "count=0"])
    try:
        hz = run_pad("topic", "hz", "pad/test/tick", "--duration", "4", "--json")
        assert hz.returncode == 0, hz.stderr
        assert "nothing reached" not in hz.stderr     # a router is there: no warning
        rate = json.loads(hz.stdout.strip().splitlines()[-1])["rate_hz"]
        assert 20 < rate < 80, rate  # a 50 Hz source, measured on a busy 2-core machine
        ls = run_pad("topic", "list", "--duration", "2", "--json")
        info = json.loads(ls.stdout.strip().splitlines()[-1])
        assert info["keys"]["pad/test/tick"]["schema"] == "pad.Tick"
        assert "ticker" in info["actors"]
    finally:
        ticker.terminate()
        assert ticker.wait(20) == 0  # SIGTERM is a clean stop


@pytest.mark.timeout(900)   # a real-time demonstration, then its replay at full speed
def test_demo_runs_end_to_end(tmp_path, endpoint, small_pad_model):
    """The main job: demonstration → recognizers → registrar → compiler → a skill script (with
    the tests' small model, trained with a stand-in object recognizer: what is under test is
    the pipeline, not the recognizer's accuracy)."""
    r = run_pad("demo", "--out", str(tmp_path), "--model", str(small_pad_model), "--json",
                timeout=900)
    assert r.returncode == 0, r.stdout + r.stderr
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert res["ok"] is True and res["steps"] == 6
    # every level ran and the script holds one compiled step per recognized step; a step
    # without a state says why (the demo's accuracy is a figure, see the README, not a test)
    counts = res["counts"]
    assert counts["pad/recog/objects"] > 0 and counts["pad/recog/low"] > 0
    assert counts["pad/recog/step"] >= 1
    assert counts["pad/recog/state"] == counts["pad/recog/step"] == counts["pad/script/step"]
    # every actor's CPU time is reported; the object recognizer's is a real share of it
    cpu = res["actor_cpu_s"]
    assert set(cpu) >= {"objects", "actions", "scanner", "recorder"}
    assert abs(sum(cpu.values()) + res["launcher_cpu_s"] - res["cpu_s"]) < 0.05
    assert cpu["objects"] > 1.0 and res["launcher_cpu_s"] > 0
    assert 0.0 < res["machine_busy"] <= 1.05
    # the simulated Baxter took every compiled step: done, or failed with the reason
    executed = res["executed"]["steps"]
    assert [e["step"] for e in executed] == list(range(counts["pad/script/step"]))
    assert all(e["reason"] for e in executed if e["status"] == "failed")
    script = json.loads(open(res["script"]).read())
    assert len(script["steps"]) == counts["pad/recog/step"]
    assert all(s["reason"] for s in script["steps"] if s["status"] == "failed")
    assert res["replay"]["identical"] and res["replay"]["sent"] == res["replay"]["received"]
    assert res["counts"]["pad/sensor/glove"] == res["counts"]["pad/truth/body"]
    assert (tmp_path / "recording.rrd").is_file()
    check = run_pad("script", "check", res["script"])
    assert check.returncode == 0, check.stdout + check.stderr

    # the replay regression: the recorded sensor streams, without the simulator and as fast as
    # they go (not at the live run's pace), recompile the same script byte for byte (same seed)
    r2 = run_pad("demo", "--replay", str(tmp_path / "recording.rrd"), "--speed", "max", "--out",
                 str(tmp_path / "replay"), "--model", str(small_pad_model), "--json",
                 timeout=600)
    assert r2.returncode == 0, r2.stdout + r2.stderr
    res2 = json.loads(r2.stdout.strip().splitlines()[-1])
    assert res2["same_script"] is True and res2["steps_right"] == res["steps_right"]
    # perception is timed on this run's clock: the replayed bytes carry the first run's stamps
    assert 0 < res2["perception_s"] < res2["wall_s"] and 0 < res["perception_s"] < res["wall_s"]
    assert res2["counts"].get("pad/truth/body", 0) == 0   # no simulator in that graph


def test_perception_time_of_a_replay_is_read_on_the_recorders_clock():
    """A replay republishes recorded bytes, publication stamps of the first run included: its
    perception time runs from the first sensor message's arrival to the last script step's. A
    live run's is on the publication stamps (a restarted recorder stamps what it recovers
    with the time it recovered it)."""
    from types import SimpleNamespace as Row

    from pad.demo import perception_time_s

    s = 10 ** 9
    replay = [Row(key="pad/sensor/skeleton", t_pub=1_000 * s, recv_ns=5_000 * s),
              Row(key="pad/recog/low", t_pub=5_001 * s, recv_ns=5_001 * s),
              Row(key="pad/script/step", t_pub=5_020 * s, recv_ns=5_020 * s + 5)]
    assert perception_time_s(replay, replayed=True) == 20.0
    assert perception_time_s(replay[:2], replayed=True) is None      # no step compiled
    recovered = [Row(key="pad/sensor/skeleton", t_pub=5_000 * s, recv_ns=5_015 * s),
                 Row(key="pad/script/step", t_pub=5_030 * s, recv_ns=5_030 * s)]
    assert perception_time_s(recovered) == 30.0


def test_demo_trains_first_when_the_model_is_missing_or_the_default_one_is_stale(tmp_path,
                                                                               monkeypatch):
    from types import SimpleNamespace

    from pad.demo import DEFAULT_MODEL, training_needed
    from pad.training import PROTOCOL

    monkeypatch.chdir(tmp_path)
    live, replay = SimpleNamespace(replay=None), SimpleNamespace(replay="rec.rrd")
    assert training_needed(tmp_path / "none", live) == "no trained model there"
    assert training_needed(tmp_path / "none", replay) == "no trained model there"
    default = tmp_path / DEFAULT_MODEL
    default.mkdir(parents=True)
    (default / "model.json").write_text(json.dumps({"meta": {"protocol": 1}}))
    assert training_needed(Path(DEFAULT_MODEL), live) == (
        f"trained under protocol 1, this PAD trains under {PROTOCOL}")
    assert training_needed(Path(DEFAULT_MODEL), replay) == ""   # the recording's model
    mine = tmp_path / "mine"              # a model named with --model is the user's: kept
    mine.mkdir()
    (mine / "model.json").write_text(json.dumps({"meta": {"protocol": 1}}))
    assert training_needed(mine, live) == ""
    (default / "model.json").write_text(json.dumps({"meta": {"protocol": PROTOCOL}}))
    assert training_needed(Path(DEFAULT_MODEL), live) == ""


def test_demo_bus_check_pipeline(tmp_path, endpoint):
    r = run_pad("demo", "--pipeline", "bus-check", "--speed", "max", "--frames", "500",
                "--out", str(tmp_path), "--json", timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert res["ok"] is True
    assert res["checks"]["replay byte-identical, same order"]["got"] is True


def test_execute_runs_a_script_through_the_executor_actor(tmp_path, endpoint):
    from pad.evals.execution import six_step_script

    f = tmp_path / "six.json"
    six_step_script().write(f)
    r = run_pad("execute", str(f), "--out", str(tmp_path / "x"), "--json", timeout=600)
    assert r.returncode in (0, 1), r.stdout + r.stderr
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert [s["step"] for s in res["steps"]] == list(range(6)) and res["done"] >= 1
    assert all(s["reason"] for s in res["steps"] if s["status"] == "failed")
    assert (r.returncode == 0) == (res["done"] == 6)
    # the parts were tracked through the robot Xtion's markers actor, frame for frame
    from collections import Counter

    from pad.recording import read_raw

    keys = Counter(row.key for row in read_raw(res["recording"]))
    assert keys["pad/sensor/robot_markers"] == keys["pad/truth/robot/objects"] > 100
    (tmp_path / "bad.json").write_text('{"format": "pad.SkillScript", "version": 1, "steps": [{}]}')
    bad = run_pad("execute", str(tmp_path / "bad.json"))
    assert bad.returncode == 2 and "steps[0].action" in bad.stderr and "Traceback" not in bad.stderr


def test_demo_table_lift_runs_the_chapter_over_the_bus(tmp_path, endpoint):
    """Ch. 2 as processes: calibration, size bias, demonstrations, reach, guided Q-learning,
    lifting. (That the same seed gives the same policy and the same lift, in lockstep, is
    checked by the flood test below: its clean and flooded runs share a seed and every figure
    here.)"""
    r = run_pad("demo", "table-lift", "--speed", "max", "--out", str(tmp_path / "0"), "--json",
                timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert res["ok"] is True and res["restarts"] == 0 and res["rejected"] == 0
    assert max(res["reach_error_mm"].values()) < 10.0            # a table pose never seen
    assert res["calibration_rms_mm"] < 2.0 and res["demonstrations"] == 10
    assert res["trials"] >= 90 and len(res["policy_moves_m"]) == 5
    assert res["lift_tilt_rms_mm"] < 40.0                        # holding still: ~100 mm
    assert all("marker" in why for why in res["hold_reasons"])   # a held frame says which marker
    assert (tmp_path / "0" / "recording.rrd").is_file()


def test_eval_table_lift_small(tmp_path):
    r = run_pad("eval", "table-lift", "--runs", "2", "--reach-poses", "1", "--lift-runs", "1",
                "--model-runs", "5", "--fine-runs", "2", "--continuous-runs", "2",
                "--out", str(tmp_path), "--json", timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert res["optimal_policy"] == [0.05, 0.02, 0.0, -0.02, -0.05]
    assert set(res["trials_to_optimal"]) == {"random", "guided"}
    assert len(res["lifting"]) == 4 and len(res["png"]) == 3
    assert all((tmp_path / p.split("/")[-1]).is_file() for p in res["png"])
    bad = run_pad("eval", "table-lift", "--runs", "0")
    assert bad.returncode == 2 and "argument --runs: 0 must be ≥ 1" in bad.stderr and "Traceback" not in bad.stderr


def _chaos_flood(tmp_path, count: int, speed: str) -> dict:
    r = run_pad("chaos", "flood", "--count", str(count), "--speed", speed, "--out",
                str(tmp_path), "--json", timeout=1200)
    assert r.returncode in (0, 1) and r.stdout.strip(), r.stdout + r.stderr
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert r.returncode == (0 if res["ok"] else 1), r.stdout + r.stderr
    return res


def test_chaos_flood_rejects_and_counts_everything_and_changes_nothing(tmp_path, endpoint):
    """Issue 8's flood, a fast subset: malformed payloads on every key the table-lifting graph
    reads, while it runs."""
    res = _chaos_flood(tmp_path, 3000, "max")
    assert res["flooder_error"] is None and sum(res["sent_per_key"].values()) == 3000
    assert res["died"] == [] and res["restarts"] == 0
    assert res["every_rejection_counted"], (res["rejected"], res["expected_rejections"])
    assert sum(res["expected_rejections"].values()) > 3000     # most keys have 2+ readers
    assert res["figures_unchanged"], res["changed"]   # and so the same seed, the same run:
    assert all(res["clean"][k] is not None for k in ("policy_moves_m", "visits_per_state",
                                                     "lift_tilt_rms_mm", "reach_error_mm"))
    assert res["recorder_kept"] == 3000                         # nothing lost from the .rrd
    assert res["ok"] is True


@pytest.mark.slow
def test_chaos_flood_100k(tmp_path, endpoint):
    res = _chaos_flood(tmp_path, 100_000, "realtime")
    assert res["ok"] is True, res


@pytest.mark.slow
@pytest.mark.timeout(1800)   # three demos (clean, two kills): 5 min here, over pytest's 300 s
def test_chaos_kill_of_the_object_recognizer_and_the_executor_leaves_script_and_execution(
        tmp_path):
    """Issue 8: kill -9 mid-demo of the two actors with the most state (the object recognizer:
    templates, scene memory, tracks; the executor: the robot's world): restarted, rebuilt from
    the recording, the script byte-identical and the execution the same as the clean run's."""
    r = run_pad("chaos", "kill", "--actors", "objects,executor", "--out", str(tmp_path),
                "--json", timeout=1800)
    assert r.returncode in (0, 1) and r.stdout.strip(), r.stdout + r.stderr
    res = json.loads(r.stdout.strip().splitlines()[-1])
    for name, run in res["runs"].items():
        assert run["killed"] and run["restarts"] == 1, (name, run)
        assert run["same_script"] and run["same_execution"], (name, run)
        assert run["rebuilt_s"] is not None, (name, run)
    assert res["ok"] is True and r.returncode == 0
