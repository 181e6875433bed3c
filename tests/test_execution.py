"""Ch. 6 on arrays and in the simulated Baxter: the S' mapping (Eq. 6.6, 6.7), basic actions
reproduced relative to a part (Eq. 6.5), millimetre IK, a script step executed and repeated until
its state, the failure reasons, and the executor actor's emergency stop."""
import asyncio
import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pad.core import execution as X
from pad.sims import robot_tasks as RT


def _G(rng):
    return RT.T(rng.uniform(-0.3, 0.3, 3), Rotation.random(random_state=rng).as_matrix())


def test_marker_state_maps_back_to_the_model_state():
    rng = np.random.default_rng(0)
    S, T_r2a, T_p2a, T_ref = _G(rng), _G(rng), _G(rng), _G(rng)
    S_m = X.marker_state(S, T_r2a, T_p2a)
    # the goal pose of P1 from P2's tracked marker pose is T_ref · S
    assert np.allclose(X.goal_pose(T_ref @ T_r2a, S_m, T_p2a), T_ref @ S)
    # Eq. 6.6 with no pose change is Eq. 6.7's state carried over
    I = np.eye(4)
    assert np.allclose(X.carried_marker_state(S_m, I, I, I, I), S_m)
    # with the markers on the models' origins Eq. 6.6 is Eq. 5.10: S_i = T_ri⁻¹ · S_{i−1} · T_pi
    T_ri, T_pi = _G(rng), _G(rng)
    assert np.allclose(X.carried_marker_state(S, T_ri, T_pi, I, I),
                       np.linalg.inv(T_ri) @ S @ T_pi)
    turned = S @ RT.T([0, 0, 0], Rotation.from_euler("z", 40, degrees=True).as_matrix())
    assert X.state_error(turned, S, axis_free=True)[1] < 1e-6
    assert X.state_error(turned, S, axis_free=False)[1] == pytest.approx(40, abs=1e-6)


def test_basic_action_reproduced_relative_to_a_new_part_pose():
    rng = np.random.default_rng(1)
    demos = RT.demonstrations("hammering", "bolt", 8, rng)
    goal = RT.action_goal("hammering", "bolt")
    skill = X.BasicAction.learn("hammering", demos, goal[:3, :3])
    path, sigma = skill.path()
    assert path.shape == (X.STEPS, 4, 4)
    assert np.linalg.norm(path[-1][:3, 3] - goal[:3, 3]) < 0.003   # tight at the end …
    assert sigma[-1, :2].max() < 0.003 and sigma[0, :3].mean() > 3 * sigma[-1, :3].mean()
    T_part = RT.T([0.6, 0.1, -0.18], Rotation.from_euler("z", 0.7).as_matrix())
    out = skill.reproduce(T_part)
    assert np.allclose(out[-1], T_part @ path[-1])                # Eq. 6.5


def test_ik_reaches_the_millimetre_where_pybullets_default_does_not():
    from pad.evals.execution import ik_accuracy

    ik = ik_accuracy(2, n=8)
    assert ik["reached"] == ik["poses"] and ik["worst_mm"] < 1.0
    assert ik["pybullet_default_median_mm"] > 10 * max(ik["worst_mm"], 0.01)


@pytest.fixture(scope="module")
def skills():
    from pad.execution import learn_skills

    return learn_skills(0)


def test_a_script_step_runs_repeats_and_is_deterministic(skills):
    from pad.evals.execution import four_step_scripts, true_state_ok
    from pad.execution import run_script

    name, script, done = four_step_scripts()[1]          # hammering the bolt
    a = run_script(script, skills, 3, done)
    b = run_script(script, skills, 3, done)
    ra, rb = a["steps"][0], b["steps"][0]
    assert (ra.ok, ra.repetitions, ra.state_error_mm) == (rb.ok, rb.repetitions, rb.state_error_mm)
    assert ra.ok and ra.repetitions >= 3, ra               # 34 mm, 12 mm a strike
    assert true_state_ok(a["final"], script.steps[0])[0]   # the world agrees, not just the robot
    assert a["calibration"].error_m < 0.01


def test_failures_say_why(skills):
    from pad.core.script import SkillScript, SkillStep
    from pad.execution import classify, run_script
    from pad.sims.markers import MarkerModel

    odd = SkillScript([SkillStep(0, "sawing", "saw", "long board", "red board", np.eye(4))])
    r = run_script(odd, skills, 0)["steps"][0]
    assert not r.ok and classify(r.reason) == "no basic action"
    S = RT.seated_pose("bolt", "inserting")
    blind = MarkerModel(mean_pos_error_m=0.08)             # a tracker 8 cm off per frame
    fails = [run_script(SkillScript([SkillStep(0, "inserting", None, "bolt", "red board", S,
                                               ambiguous=["phi"])]), skills, k,
                        markers=blind)["steps"][0] for k in range(3)]
    assert not any(f.ok for f in fails)
    assert all(classify(f.reason) in X.FAILURES for f in fails), [f.reason for f in fails]


def test_emergency_stop_halts_a_step_between_repetitions(skills):
    """The stop pressed while the hammer is striking: no further point of any path is followed."""
    import threading

    from pad.evals.execution import four_step_scripts
    from pad.execution import SimRobot, calibrate, layout, start_state, xtion_in_base
    from pad.sims.baxter import BaxterWorld
    from pad.sims.markers import MarkerModel

    _, script, done = four_step_scripts()[1]
    st = script.steps[0]
    rng = np.random.default_rng([3, 67])
    T_bx, mk = xtion_in_base(), MarkerModel()
    with BaxterWorld(start_state(done, layout(rng))) as w:
        robot = SimRobot(w, skills, calibrate(w, T_bx, mk, rng), T_bx, rng, mk)
        robot.stop_event = threading.Event()
        seen = []

        def press(res):
            seen.append(res.repetitions)
            robot.stop_event.set()
            robot.motion_at_stop = robot.motion_s

        r = X.execute_step(robot, skills, 0, st.action, st.tool, st.part1, st.part2, st.T, True,
                           progress=press)
    assert seen == [1] and not r.ok and r.reason == "emergency stop"
    assert robot.motion_s == robot.motion_at_stop      # not one more point after the stop


def test_executor_actor_halts_on_the_emergency_stop():
    from pad import schemas as S
    from pad.actors.executor import Config, run
    from pad.evals.execution import six_step_script
    from pad.testing import run_actor

    st = six_step_script().steps[0]
    step = S.ScriptStep(index=0, step_json=json.dumps(st.to_dict()), ok=True)
    node = run_actor(run, Config(demos=4), [
        ("pad/control/estop", S.EmergencyStop(reason="test: operator pressed it")),
        ("pad/script/step", step),
        ("pad/script/step", S.ScriptStep(index=1, step_json="{not json", ok=True))])
    prog = [m for _, m in node.outputs["pad/robot/progress"]]
    assert prog and prog[-1].status == "failed" and prog[-1].reason == "emergency stop"
    assert node.rejections and "step_json" in str(node.rejections[0])


def test_executor_actor_stopped_mid_step_halts_the_robot_and_leaves_the_queued_steps():
    """A stop of the actor (SIGINT/SIGTERM: ``node.stopping``) halts the robot at its next path
    point, as the emergency stop does, and says so; the steps still queued are not executed (a
    Ctrl-C'd demo waited for the step under way, the launcher killing the executor at 10 s)."""
    from pad import schemas as S
    from pad.actors.executor import Config, run
    from pad.evals.execution import six_step_script
    from pad.testing import StopsAtRead as StopsAt

    steps = [S.ScriptStep(index=k, step_json=json.dumps(st.to_dict()), ok=True)
             for k, st in enumerate(six_step_script().steps[:2])]
    node = StopsAt([("pad/script/step", m) for m in steps], at=20)
    asyncio.run(run(node, Config(demos=4, tracker="internal")))
    prog = [m for _, m in node.outputs["pad/robot/progress"]]
    assert prog and {m.step for m in prog} == {0}          # step 1 was left in the queue
    assert prog[-1].status == "failed"
    assert prog[-1].reason == "stopped: the executor was stopped during the step"


def test_bad_steps_are_refused_before_any_motion(skills):
    from pad.core.script import SkillScript, SkillStep
    from pad.execution import run_script

    S = RT.seated_pose("bolt", "inserting")
    far = S.copy()
    far[:3, 3] = [1.2, 0.0, 0.0]                         # 1.2 m beyond the board: out of reach
    stretched = S.copy()
    stretched[:3, :3] *= 2.0
    nan = S.copy()
    nan[0, 3] = np.nan
    cases = [(SkillStep(0, "hammering", "wrench", "bolt", "red board", S), "takes the hammer"),
             (SkillStep(0, "inserting", "hammer", "bolt", "red board", S), "takes no tool"),
             (SkillStep(0, "inserting", None, "bolt", "blue board", S), "no P2 'blue board'"),
             (SkillStep(0, "inserting", None, "bolt", "red board", stretched), "not a rigid"),
             (SkillStep(0, "inserting", None, "bolt", "red board", nan), "not a finite"),
             (SkillStep(0, "inserting", None, "bolt", "red board", far),
              "refused before any motion")]
    for step, words in cases:
        r = run_script(SkillScript([step]), skills, 0)
        res = r["steps"][0]
        assert not res.ok and words in res.reason, (words, res.reason)
        assert r["paths"] == [] and r["motion_s"] == 0.0, words    # nothing moved


def test_resolved_urdf_is_written_once_per_content(tmp_path, monkeypatch):
    """The resolved Baxter URDF goes to one content-addressed cache file shared by every process
    (a temporary directory per process used to be left behind by each)."""
    from pad.sims import baxter as B

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    a = B._cached_file("<robot name='a'/>", "baxter-{}.urdf")
    assert a.parent == tmp_path / "pad" and a.read_text() == "<robot name='a'/>"
    mtime = a.stat().st_mtime_ns
    assert B._cached_file("<robot name='a'/>", "baxter-{}.urdf") == a
    assert a.stat().st_mtime_ns == mtime                      # not rewritten
    b = B._cached_file("<robot name='b'/>", "baxter-{}.urdf")
    assert b != a and b.read_text() == "<robot name='b'/>"
    assert sorted(p.name for p in (tmp_path / "pad").iterdir()) == sorted([a.name, b.name])
