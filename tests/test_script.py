"""Skill-script files (Eq. 5.7, 5.19): round trip, validation naming the field, the compiler."""
from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pad.core.script import ScriptCompiler, ScriptError, parse, state_numbers
from tests.conftest import run_pad

ACTIONS = ("inserting", "hammering")
OBJECTS = ("bolt", "red board", "hammer")


def _T(d_mm=(43.0, 0.0, 20.0), euler_deg=(0.0, 0.0, 30.0)):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", euler_deg, degrees=True).as_matrix()
    T[:3, 3] = np.asarray(d_mm) / 1000
    return T


def _compiled():
    c = ScriptCompiler({"seed": 0})
    assert c.step(0, "inserting", "", "bolt", "", 10, 20, 0.9) is None   # waits for its state
    s0 = c.state(0, True, "", _T(), 0.8, 0.0015, [], "red board")
    assert s0.status == "ok" and s0.part2 == "red board" and s0.tool is None
    c.state(1, False, "registration failed (part): clouds do not overlap", np.eye(4), 0, 0, [],
            "red board")
    s1 = c.step(1, "hammering", "hammer", "bolt", "", 30, 40, 0.7)
    assert s1.status == "failed" and s1.T is None and "do not overlap" in s1.reason
    return c.script


def test_a_state_no_assembly_could_have_is_a_failed_step_not_an_ok_one():
    """The compiler and the reader keep one rule: a registered state that puts part1 over
    MAX_OFFSET_M from part2 is written as a failed step (the reader would refuse it as 'ok')."""
    c = ScriptCompiler({"seed": 0})
    c.step(0, "inserting", "", "bolt", "", 10, 20, 0.9)
    s = c.state(0, True, "", _T((1500.0, 0.0, 0.0)), 0.8, 0.0015, [], "red board")
    assert s.status == "failed" and s.T is None and "1.5 m from part2" in s.reason
    assert parse(c.script.to_json(), actions=ACTIONS, objects=OBJECTS).steps[0].status == "failed"


def test_eq_5_9_numbers_of_a_state():
    n = state_numbers(_T((1.0, 2.0, 3.0), (5.0, -4.0, 30.0)))
    assert n["D_x_mm"] == pytest.approx(1.0) and n["D_z_mm"] == pytest.approx(3.0)
    assert (n["psi_deg"], n["theta_deg"], n["phi_deg"]) == pytest.approx((5.0, -4.0, 30.0),
                                                                         abs=1e-3)


def test_round_trip_and_table():
    script = _compiled()
    again = parse(script.to_json(), actions=ACTIONS, objects=OBJECTS)
    assert [s.status for s in again.steps] == ["ok", "failed"]
    assert np.allclose(again.steps[0].T, script.steps[0].T, atol=1e-6)
    rows = script.table()
    assert rows[0][:5] == ("1", "inserting", "N/A", "bolt", "red board")
    assert "43.0 mm" in rows[0][5] and rows[1][5].startswith("failed:")


@pytest.mark.parametrize("edit, field", [
    (lambda s: s["steps"][0]["state"].update(T=[[1, 0, 0], [0, 1, 0], [0, 0, 1]]),
     r"steps\[0\]\.state\.T: expected a 4×4 matrix"),
    (lambda s: s["steps"][0].update(action="juggling"), r"steps\[0\]\.action: unknown action"),
    (lambda s: s["steps"][0]["state"]["T"][0].__setitem__(0, 2.0),
     r"steps\[0\]\.state\.T: not a rigid transform"),
    (lambda s: s["steps"][0]["state"].update(D_x_mm=99.0), r"steps\[0\]\.state\.D_x_mm: 99.0 does not match T"),
    # millimetres written into T: the part would sit 43 m from its reference
    (lambda s: s["steps"][0]["state"]["T"][0].__setitem__(3, 43.0),
     r"steps\[0\]\.state\.T: part1 is 43 m from part2; .* a unit mistake"),
    (lambda s: s["steps"][1].update(state=s["steps"][0]["state"]), r"steps\[1\]\.state: a failed step"),
    (lambda s: s.update(version=7), "version 7 is not 1"),
    (lambda s: s["steps"][0].update(part1=3), r"steps\[0\]\.part1: expected a string"),
    (lambda s: s["steps"][0].update(part1=s["steps"][0]["part2"]),
     r"steps\[0\]\.part2: 'red board' is part1 too"),
    (lambda s: s["steps"][0]["state"].update(D_x_mm=float("nan")),
     r"steps\[0\]\.state\.D_x_mm: expected a finite number"),
    (lambda s: s["steps"][0].update(index="abc"),
     r"steps\[0\]\.index: expected an integer greater than -1"),
    (lambda s: s["steps"][0].update(index=-4), r"steps\[0\]\.index: expected an integer"),
    (lambda s: s["steps"][1].update(index=0),
     r"steps\[1\]\.index: expected an integer greater than 0"),
    (lambda s: s["steps"][0].update(t_start_ns="soon"), r"steps\[0\]\.t_start_ns: expected an integer"),
    (lambda s: s["steps"][0].update(confidence=5), r"steps\[0\]\.confidence: expected an object"),
    (lambda s: s["steps"][0].update(ambiguous=5), r"steps\[0\]\.ambiguous: expected a list"),
    (lambda s: s.update(meta=[1]), r"'meta' must be an object"),
    (lambda s: s["steps"][0].update(ambiguous=[["phi"]]), r"steps\[0\]\.ambiguous: expected a list"),
    (lambda s: s["steps"][0].update(confidence={"action": 10 ** 400}),
     r"steps\[0\]\.confidence: expected an object of finite numbers"),
    (lambda s: s["steps"][0]["state"].update(D_x_mm=10 ** 400),
     r"steps\[0\]\.state\.D_x_mm: expected a finite number"),
    (lambda s: s["steps"][0]["state"]["T"][0].__setitem__(3, 10 ** 400),
     r"steps\[0\]\.state\.T: not a matrix of numbers"),
])
def test_check_rejects_hand_edits_naming_the_field(edit, field):
    d = json.loads(_compiled().to_json())
    edit(d)
    with pytest.raises(ScriptError, match=field):
        parse(json.dumps(d), actions=ACTIONS, objects=OBJECTS)


def test_a_failed_step_may_name_the_reference_as_its_part():
    """The registrar reports the reference recognized as the part (part1 == part2) as a failed
    state; the compiler writes that step, so reading it back must not fail."""
    d = json.loads(_compiled().to_json())
    d["steps"][1]["part1"] = d["steps"][1]["part2"]
    assert d["steps"][1]["status"] == "failed"
    assert parse(json.dumps(d), actions=ACTIONS, objects=OBJECTS).steps[1].part1 == "red board"


def test_a_step_the_compiler_never_got_is_a_gap_not_an_error():
    d = json.loads(_compiled().to_json())
    d["steps"][1]["index"] = 3
    assert [s.index for s in parse(json.dumps(d), actions=ACTIONS, objects=OBJECTS).steps] == [0, 3]


def test_pad_script_check_and_show_cli(tmp_path):
    f = _compiled().write(tmp_path / "s.json")
    r = run_pad("script", "show", str(f))
    assert r.returncode == 0 and "inserting" in r.stdout and "failed" in r.stdout
    d = json.loads(f.read_text())
    d["steps"][0]["state"]["T"][3] = [0, 0, 1, 1]
    f.write_text(json.dumps(d))
    r = run_pad("script", "check", str(f))
    assert r.returncode == 2 and "state.T: the last row must be 0 0 0 1" in r.stderr
    assert "Traceback" not in r.stderr


def test_pad_execute_refuses_a_step_it_could_not_run_before_starting_the_graph(tmp_path):
    """An 'ok' step without its part would run the graph for 18 s and then fail ("no basic
    action 'inserting:' learned"): refused up front, as a script without steps is."""
    d = json.loads(_compiled().to_json())
    d["steps"][0]["part1"] = ""
    f = tmp_path / "s.json"
    f.write_text(json.dumps(d))
    for args in (("execute", str(f), "--out", str(tmp_path / "x")),
                 ("eval", "execution", "--script", str(f), "--runs", "1")):
        r = run_pad(*args)
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
        assert "steps[0]: an 'ok' step needs its action and part1" in r.stderr, r.stderr
