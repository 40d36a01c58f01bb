"""Inverse kinematics from Python: rigs from JointModel objects, dicts and JSON; IkSolver, CCD and FABRIK
reaching generated reachable targets (checked by an independent forward kinematics); the analytic
two-bone and aim jobs; reports, options and errors."""

import json

import numpy as np
import pytest

import numpy_reference as ref
import rigsolve
from helpers import random_quats

BONE = 0.5


def chain_skeleton(n=4):
    """A chain 'j0' (root, at the origin) ... along +Y, bones of BONE metres."""
    names = [f"j{i}" for i in range(n)]
    parents = np.arange(-1, n - 1)
    t = np.zeros((n, 3))
    t[1:, 1] = BONE
    return rigsolve.Skeleton(names, parents, translations=t)


def model_positions(skeleton, pose):
    """Joint origins in model space by numpy FK (not rigsolve's)."""
    m = ref.forward_kinematics(skeleton.parents, pose.translations, pose.rotations, pose.scales)
    return m[:, :3, 3], m[:, :3, :3]


@pytest.fixture
def skeleton():
    return chain_skeleton()


@pytest.fixture
def ball_rig(skeleton):
    joints = {f"j{i}": rigsolve.JointModel.ball() for i in range(3)}
    return rigsolve.IkRig(skeleton, joints, [("tip", "j3")])


def random_reachable(rng, rig, n):
    """n poses drawn by random parameters within the rig's limits: their tip positions are reachable."""
    lo, hi = rig.lower_bounds, rig.upper_bounds
    out = []
    for _ in range(n):
        x = rng.uniform(np.maximum(lo, -1.2), np.minimum(hi, 1.2))
        out.append(rig.params_to_pose(x))
    return out


# ---- Rigs ----------------------------------------------------------------------------------------------


def test_rig_from_objects_dict_and_json_agree(skeleton):
    objects = rigsolve.IkRig(
        skeleton,
        {"j0": rigsolve.JointModel.ball(), 1: rigsolve.JointModel.hinge((0, 0, 1), 0.0, np.radians(150))},
        [("tip", "j3", (0, 0.1, 0))],
        root_translates=True,
        translation_joint="j0",
    )
    desc = {
        "root_translates": True,
        "translation_joint": "j0",
        "joints": {"j0": {"model": "ball"}, "j1": {"model": "hinge", "axis": np.array([0, 0, 1]), "min": 0, "max": 150}},
        "effectors": [{"name": "tip", "joint": "j3", "offset": [0, 0.1, 0]}],
    }
    from_dict = rigsolve.IkRig.from_dict(skeleton, desc)
    desc["joints"]["j1"]["axis"] = [0, 0, 1]
    from_json = rigsolve.IkRig.from_json(skeleton, json.dumps(desc))
    for rig in (objects, from_dict, from_json):
        assert rig.num_params == 3 + 1 + 3
        assert rig.effector_names == ["tip"]
        assert rig.translated_root == 0
        assert rig.joint("j1").type == "hinge"
        np.testing.assert_allclose(rig.lower_bounds[3], 0.0)
        np.testing.assert_allclose(rig.upper_bounds[3], np.radians(150))
        name, joint, offset = rig.effector("tip")
        assert (name, joint) == ("tip", 3)
        np.testing.assert_allclose(offset, [0, 0.1, 0])
    assert list(objects.param_offsets) == [0, 3, -1, -1]


def test_rig_read_file(skeleton, tmp_path):
    path = tmp_path / "rig.json"
    path.write_text(json.dumps({"joints": {"j1": {"model": "ball"}}, "effectors": [{"name": "e", "joint": "j2"}]}))
    rig = rigsolve.IkRig.read(skeleton, path)
    assert rig.num_params == 3 and rig.find_effector("e") == 0 and rig.find_effector("x") == -1
    with pytest.raises(ValueError, match="missing.json"):
        rigsolve.IkRig.read(skeleton, tmp_path / "missing.json")


def test_rig_errors_carry_the_cpp_message(skeleton):
    with pytest.raises(ValueError, match=r"joints.j1.max: expected a number"):
        rigsolve.IkRig.from_dict(skeleton, {"joints": {"j1": {"model": "hinge", "axis": [0, 0, 1], "min": 0, "max": "x"}}})
    with pytest.raises(ValueError, match=r"no joint named 'nope'"):
        rigsolve.IkRig.from_json(skeleton, '{"joints": {"nope": {"model": "ball"}}}')
    with pytest.raises(ValueError):
        rigsolve.IkRig.from_json(skeleton, "{not json")
    with pytest.raises(ValueError, match="axis"):
        rigsolve.IkRig(skeleton, {"j0": rigsolve.JointModel.hinge((0, 0, 0), 0, 1)})
    with pytest.raises(ValueError, match="no joint named 'hand'"):
        rigsolve.IkRig(skeleton, {"hand": rigsolve.JointModel.ball()})
    with pytest.raises(TypeError, match="JointModel"):
        rigsolve.IkRig(skeleton, {"j0": "ball"})
    with pytest.raises(ValueError, match=r"axis: expected shape \(3,\)"):
        rigsolve.JointModel.hinge((0, 1), 0, 1)


def test_params_round_trip(rng, ball_rig):
    x = rng.uniform(-1, 1, size=ball_rig.num_params)
    pose = ball_rig.params_to_pose(x)
    assert ball_rig.pose_within_limits(pose)
    pose2 = ball_rig.params_to_pose(ball_rig.pose_to_params(pose))
    np.testing.assert_allclose(np.abs(np.sum(pose.rotations * pose2.rotations, axis=1)), 1, atol=1e-12)
    np.testing.assert_allclose(ball_rig.rest_params(), 0)


# ---- IkSolver ------------------------------------------------------------------------------------------


def test_solver_reaches_reachable_targets(rng, skeleton, ball_rig):
    solver = rigsolve.IkSolver(ball_rig, [rigsolve.position_target("tip", (0, 1, 0))], start="rest", max_restarts=4)
    for goal_pose in random_reachable(rng, ball_rig, 20):
        goal = model_positions(skeleton, goal_pose)[0][3]
        targets = [rigsolve.position_target("tip", goal)]
        pose, report = solver.solve(targets)
        assert report.status == "converged" and report.ok, report.message
        tip = model_positions(skeleton, pose)[0][3]
        np.testing.assert_allclose(tip, goal, atol=1e-5)
        assert report.position_errors.shape == (1,) and report.position_errors[0] <= 1e-5
        assert report.iterations >= 1 and report.time_us > 0
        assert ball_rig.pose_within_limits(pose)


def test_pose_target_and_locked_values_kept(rng, skeleton, ball_rig):
    goal_pose = random_reachable(rng, ball_rig, 1)[0]
    p, r = model_positions(skeleton, goal_pose)
    q = ref.matrix_to_quat(r[3])
    start = skeleton.rest_pose()
    start.scales[3] = 2.0  # a value outside the problem (the tip's uniform scale): kept
    pose, report = rigsolve.IkSolver(ball_rig, [rigsolve.pose_target(0, p[3], q)], start="rest").solve(
        [rigsolve.pose_target(0, p[3], q)], start)
    assert report.ok, report.message
    p2, r2 = model_positions(skeleton, pose)
    np.testing.assert_allclose(p2[3], p[3], atol=1e-5)
    np.testing.assert_allclose(r2[3] / 2.0, r[3], atol=1e-4)
    assert pose.scales[3, 0] == 2.0 and start.rotations[0, 3] == 1.0  # the input pose is not modified


def test_hinge_limits_hold_and_unreachable_reported(skeleton):
    rig = rigsolve.IkRig(skeleton, {"j1": rigsolve.JointModel.hinge((0, 0, 1), 0.0, 0.5)}, [("tip", "j3")])
    solver = rigsolve.IkSolver(rig, [rigsolve.position_target("tip", (0, 0, 0))])
    pose, report = solver.solve([rigsolve.position_target("tip", (0, -5, 0))])
    assert report.status == "unreachable_best_effort" and report.message
    assert report.max_position_error > 1
    assert rig.pose_within_limits(pose)
    angle = 2 * np.arctan2(np.linalg.norm(pose.rotations[1, :3]), pose.rotations[1, 3])
    assert angle <= 0.5 + 1e-9


def test_evaluate_matches_solver_errors(rng, skeleton, ball_rig):
    goal = model_positions(skeleton, random_reachable(rng, ball_rig, 1)[0])[0][3]
    targets = [rigsolve.position_target("tip", goal)]
    report = ball_rig.evaluate(targets, skeleton.rest_pose())
    rest_tip = model_positions(skeleton, skeleton.rest_pose())[0][3]
    np.testing.assert_allclose(report.position_errors[0], np.linalg.norm(rest_tip - goal), rtol=1e-12)


def test_aim_and_pole_targets(skeleton):
    rig = rigsolve.IkRig(skeleton, {f"j{i}": rigsolve.JointModel.ball() for i in range(3)},
                         [("tip", "j3"), ("mid", "j2")])
    aim = rigsolve.aim_target("mid", (0, 1, 0), (1.0, 1.0, 0.0))
    assert aim.type == "aim" and aim.effector == "mid"
    pose, report = rigsolve.IkSolver(rig, [aim]).solve([aim])
    assert report.ok, report.message
    pole = rigsolve.pole_target("tip", (0, 0.5, 1))
    assert pole.type == "pole"
    rigsolve.IkSolver(rig, [rigsolve.position_target("tip", (0.3, 1.2, 0)), pole])


def test_solver_releases_gil_and_is_thread_safe(rng, skeleton, ball_rig):
    import threading

    goals = [model_positions(skeleton, p)[0][3] for p in random_reachable(rng, ball_rig, 8)]
    solver = rigsolve.IkSolver(ball_rig, [rigsolve.position_target("tip", goals[0])], start="rest", max_restarts=4)
    results = {}

    def work(i):
        results[i] = solver.solve([rigsolve.position_target("tip", goals[i])])[1].status

    threads = [threading.Thread(target=work, args=(i,)) for i in range(len(goals))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all(s == "converged" for s in results.values())


# ---- Options -------------------------------------------------------------------------------------------


def test_solver_options_default_to_cpp(ball_rig):
    defaults = rigsolve.default_options("ik_solver")
    solver = rigsolve.IkSolver(ball_rig, [rigsolve.position_target("tip", (0, 1, 0))])
    assert solver.options == defaults
    assert defaults["backend"] == "builtin" and defaults["start"] == "pose"
    changed = rigsolve.IkSolver(ball_rig, [rigsolve.position_target("tip", (0, 1, 0))], max_iterations=7,
                                start="mid-range", seed=3, polish=False, rest_weight=0.5)
    o = changed.options
    assert (o["max_iterations"], o["start"], o["seed"], o["polish"], o["rest_weight"]) == (7, "mid-range", 3, False, 0.5)
    changed.set_options(max_iterations=9)
    assert changed.options["max_iterations"] == 9 and changed.options["seed"] == 3
    assert set(rigsolve.default_options("ccd")) >= {"max_iterations", "max_step_angle"}
    assert rigsolve.default_options("fabrik")["chain_root"] == -1


def test_backend_keyword_selects_the_solver_that_runs(skeleton, ball_rig):
    """backend="builtin" (the default) and "ceres" both solve; Ceres' own Levenberg-Marquardt takes
    another number of iterations on the same problem, and set_options switches between them."""
    layout = [rigsolve.position_target("tip", (0.4, 1.0, 0.3))]
    reports = {}
    for backend in ["builtin", "ceres"]:
        solver = rigsolve.IkSolver(ball_rig, layout, backend=backend, start="rest")
        assert solver.options["backend"] == backend
        pose, report = solver.solve(layout)
        assert report.status == "converged", (backend, report.message)
        tip, _ = model_positions(skeleton, pose)
        assert np.linalg.norm(tip[3] - (0.4, 1.0, 0.3)) < 1e-5
        reports[backend] = report.iterations
    assert reports["builtin"] != reports["ceres"], reports
    solver = rigsolve.IkSolver(ball_rig, layout, start="rest")
    solver.set_options(backend="ceres")
    assert solver.solve(layout)[1].iterations == reports["ceres"]
    solver.set_options(backend="builtin")
    assert solver.solve(layout)[1].iterations == reports["builtin"]


def test_backend_old_spelling_names_the_new_one(ball_rig):
    layout = [rigsolve.position_target("tip", (0, 1, 0))]
    with pytest.raises(ValueError, match="backend: 'projected_lm' is now 'builtin'"):
        rigsolve.IkSolver(ball_rig, layout, backend="projected_lm")
    solver = rigsolve.IkSolver(ball_rig, layout)
    with pytest.raises(ValueError, match="'projected_lm' is now 'builtin'"):
        solver.set_options(backend="projected_lm")
    assert solver.options["backend"] == "builtin"
    with pytest.raises(ValueError, match="backend: 'lm' is not one of 'builtin', 'ceres'"):
        rigsolve.IkSolver(ball_rig, layout, backend="lm")


def test_solver_option_errors(ball_rig):
    layout = [rigsolve.position_target("tip", (0, 1, 0))]
    with pytest.raises(ValueError, match="IkSolverOptions: max_iterations must be >= 1"):
        rigsolve.IkSolver(ball_rig, layout, max_iterations=0)
    with pytest.raises(TypeError, match="unexpected keyword argument 'max_iteration'"):
        rigsolve.IkSolver(ball_rig, layout, max_iteration=5)
    with pytest.raises(TypeError, match="max_iterations: expected int"):
        rigsolve.IkSolver(ball_rig, layout, max_iterations=1.5)
    with pytest.raises(TypeError, match="polish: expected bool"):
        rigsolve.IkSolver(ball_rig, layout, polish=1)
    with pytest.raises(ValueError, match="start: 'middle' is not one of 'pose', 'rest', 'mid-range'"):
        rigsolve.IkSolver(ball_rig, layout, start="middle")
    with pytest.raises(ValueError, match="default_options: 'x' is not one of"):
        rigsolve.default_options("x")


def test_target_errors(skeleton, ball_rig):
    layout = [rigsolve.position_target("tip", (0, 1, 0))]
    solver = rigsolve.IkSolver(ball_rig, layout)
    with pytest.raises(ValueError, match=r"position\[1\] is nan"):
        rigsolve.position_target("tip", (0, np.nan, 0))
    with pytest.raises(ValueError, match=r"position: expected shape \(3,\)"):
        rigsolve.position_target("tip", (0, 1))
    with pytest.raises(TypeError, match="position: expected real numbers"):
        rigsolve.position_target("tip", ["a", "b", "c"])
    with pytest.raises(ValueError, match="orientation: norm"):
        rigsolve.orientation_target("tip", (0, 0, 0, 2))
    with pytest.raises(ValueError, match="no effector named 'hand'"):
        solver.solve([rigsolve.position_target("hand", (0, 1, 0))])
    with pytest.raises(ValueError):  # the layout changed: invalid input, with the solver's message
        solver.solve(layout + layout)
    with pytest.raises(ValueError, match="weight"):
        solver.solve([rigsolve.position_target("tip", (0, 1, 0), weight=-1)])
    with pytest.raises(ValueError, match=r"pose.translations: expected shape"):
        solver.solve(layout, rigsolve.Pose(chain_skeleton(3)))
    with pytest.raises(TypeError, match=r"targets\[0\]: expected a rigsolve.IkTarget"):
        solver.solve([(0, 1, 0)])


# ---- CCD and FABRIK ------------------------------------------------------------------------------------


@pytest.mark.parametrize("solve", [rigsolve.solve_ccd, rigsolve.solve_fabrik])
def test_iterative_solvers_reach_targets(rng, skeleton, ball_rig, solve):
    reached = 0
    goals = random_reachable(rng, ball_rig, 10)
    for goal_pose in goals:
        goal = model_positions(skeleton, goal_pose)[0][3]
        pose, report = solve(ball_rig, [rigsolve.position_target("tip", goal)], max_iterations=500)
        if report.ok:
            reached += 1
            np.testing.assert_allclose(model_positions(skeleton, pose)[0][3], goal, atol=1e-5)
        assert ball_rig.pose_within_limits(pose)
    assert reached >= 8


def test_iterative_solver_errors(ball_rig):
    with pytest.raises(ValueError, match="FABRIK"):
        rigsolve.solve_fabrik(ball_rig, [rigsolve.orientation_target("tip", (0, 0, 0, 1))])
    with pytest.raises(ValueError, match="max_step_angle must be > 0"):
        rigsolve.solve_ccd(ball_rig, [rigsolve.position_target("tip", (0, 1, 0))], max_step_angle=0.0)
    with pytest.raises(TypeError, match="unexpected keyword argument 'chain_root'"):
        rigsolve.solve_ccd(ball_rig, [rigsolve.position_target("tip", (0, 1, 0))], chain_root=0)


# ---- Analytic ------------------------------------------------------------------------------------------


def test_two_bone_reaches_target(skeleton):
    pose = skeleton.rest_pose()
    pose.rotations[2] = rigsolve.axis_angle_to_quaternion([0, 0, 0.3])  # a slightly bent knee
    target = np.array([0.4, 0.9, 0.2])
    out, reached = rigsolve.two_bone_ik(skeleton, pose, "j1", "j2", "j3", target, pole_vector=(0, 0, 1),
                                        mid_axis=(0, 0, -1))
    assert reached
    np.testing.assert_allclose(model_positions(skeleton, out)[0][3], target, atol=1e-9)
    far, reached = rigsolve.two_bone_ik(skeleton, pose, 1, 2, 3, (0, 10, 0.1), pole_vector=(0, 0, 1),
                                        mid_axis=(0, 0, -1))
    assert not reached and np.isfinite(far.rotations).all()
    with pytest.raises(ValueError, match="weight"):
        rigsolve.two_bone_ik(skeleton, pose, 1, 2, 3, target, weight=2.0)
    with pytest.raises(ValueError, match="no joint named 'knee'"):
        rigsolve.two_bone_ik(skeleton, pose, 1, "knee", 3, target)


def test_aim_points_forward_axis_at_target(skeleton):
    pose = skeleton.rest_pose()
    target = np.array([1.0, 2.0, 0.5])
    out, reached = rigsolve.aim_ik(skeleton, pose, "j2", target, forward=(0, 1, 0), up=(1, 0, 0),
                                   pole_vector=(1, 0, 0))
    assert reached
    p, r = model_positions(skeleton, out)
    direction = r[2] @ np.array([0, 1, 0])
    np.testing.assert_allclose(direction, (target - p[2]) / np.linalg.norm(target - p[2]), atol=1e-9)
    with pytest.raises(ValueError, match="parallel"):
        rigsolve.aim_ik(skeleton, pose, "j2", target, forward=(0, 1, 0), up=(0, 2, 0))


def test_joint_model_properties():
    m = rigsolve.JointModel.swing_twist((1, 0, 0), -0.5, 0.5, 1.0, 0.7, stiffness=0.1)
    assert m.type == "swing_twist" and m.num_params == 3 and m.stiffness == 0.1
    np.testing.assert_allclose(m.axis, [1, 0, 0])
    e = rigsolve.JointModel.euler("ZXY", (-1, -1, -1), (1, 1, 1))
    assert e.euler_order == "ZXY" and e.num_params == 3
    assert rigsolve.JointModel.locked().num_params == 0
    q = random_quats(np.random.default_rng(1), 1)[0]
    assert rigsolve.orientation_target(0, q).orientation.shape == (4,)
