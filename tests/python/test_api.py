"""The module's surface: the stub matches the exports, docstrings state shapes and quaternion order,
the build-tree package is the one under test, and the callback machinery for future solvers works."""

import ast
import os
import pathlib
import signal

import pytest

import rigsolve


def stub_names():
    stub = pathlib.Path(rigsolve.__file__).with_name("__init__.pyi")
    tree = ast.parse(stub.read_text())
    names = set()
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
        elif isinstance(node, ast.Assign):
            names.update(t.id for t in node.targets if isinstance(t, ast.Name))
    return {n for n in names if not n.startswith("_")}


def test_stub_matches_exports():
    assert stub_names() == set(rigsolve.__all__)
    exported = {n for n in dir(rigsolve._rigsolve) if not n.startswith("_")}
    assert exported == set(rigsolve.__all__), "bound but not exported, or exported but not bound"


def test_public_objects_present_as_rigsolve():
    for name in rigsolve.__all__:
        obj = getattr(rigsolve, name)
        if callable(obj):
            assert obj.__module__ == "rigsolve", name
            assert obj.__doc__, f"{name} has no docstring"


def docstrings():
    for name in rigsolve.__all__:
        obj = getattr(rigsolve, name)
        if not callable(obj):
            continue
        yield name, obj.__doc__ or ""
        if isinstance(obj, type):
            for attr, member in vars(obj).items():
                if not attr.startswith("_") and getattr(member, "__doc__", None):
                    yield f"{name}.{attr}", member.__doc__


def test_quaternion_order_stated_wherever_quaternions_appear():
    for name, doc in docstrings():
        if "quaternion" in doc.lower():
            assert "x, y, z, w" in doc, f"{name}: mentions quaternions without their x, y, z, w order"


def test_array_docstrings_state_shapes():
    for name in ["forward_kinematics", "skinning_matrices", "skin", "skin_lbs", "skin_dqs", "skin_cor",
                 "skin_blend", "rotation_centers", "dense_weights", "sparse_weights", "axis_angle_to_quaternion",
                 "Pose", "Skeleton", "MeshPrimitive", "AnimationChannel"]:
        doc = getattr(rigsolve, name).__doc__
        assert "(V, 3)" in doc or "(J, 4, 4)" in doc or "(J, 3)" in doc or "(V, k)" in doc or "(N, 3)" in doc \
            or "(K," in doc, f"{name}: no array shapes in its docstring"


def test_imported_from_the_tree_under_test():
    expected = os.environ.get("PYTHONPATH", "").split(os.pathsep)[0]
    if not expected:
        pytest.skip("PYTHONPATH not set (not run by CTest)")
    assert pathlib.Path(rigsolve.__file__).resolve().is_relative_to(pathlib.Path(expected).resolve())
    assert rigsolve.__version__.count(".") == 2


# ---- Callbacks from C++ with the GIL released (the hook future solvers use) -----------------------------


def test_callback_runs_and_stops():
    seen = []
    assert rigsolve._rigsolve._callback_loop(5, seen.append) == 5
    assert seen == [0, 1, 2, 3, 4]
    assert rigsolve._rigsolve._callback_loop(10, lambda i: i < 3) == 3  # returning False stops
    assert rigsolve._rigsolve._callback_loop(4, None) == 4


def test_callback_exception_propagates():
    def boom(i):
        if i == 2:
            raise KeyError("from the callback")

    with pytest.raises(KeyError, match="from the callback"):
        rigsolve._rigsolve._callback_loop(10, boom)


def test_ctrl_c_stops_the_loop():
    calls = []

    def interrupt(i):
        calls.append(i)
        if i == 1:
            os.kill(os.getpid(), signal.SIGINT)  # as if the user pressed Ctrl-C

    with pytest.raises(KeyboardInterrupt):
        rigsolve._rigsolve._callback_loop(1000, interrupt, sleep_seconds=0.001)
    assert len(calls) < 10


# ---- Solver keyword defaults: the stub's equal the C++ option structs' -----------------------------------


def stub_keyword_defaults(qualname):
    """{name: default} of the keyword-only parameters of a function or Class.method in the stub."""
    stub = pathlib.Path(rigsolve.__file__).with_name("__init__.pyi")
    scope = ast.parse(stub.read_text()).body
    *outer, name = qualname.split(".")
    for part in outer:
        scope = next(n for n in scope if isinstance(n, ast.ClassDef) and n.name == part).body
    fn = next(n for n in scope if isinstance(n, ast.FunctionDef) and n.name == name)
    return {a.arg: ast.literal_eval(d) for a, d in zip(fn.args.kwonlyargs, fn.args.kw_defaults)}


@pytest.mark.parametrize("qualname, options", [
    ("IkSolver.__init__", "ik_solver"),
    ("solve_ccd", "ccd"),
    ("solve_fabrik", "fabrik"),
    ("PoseFitter.__init__", "pose_fit"),
    ("fit_weights", "weight_fit"),
    ("fit_transforms", "transform_fit"),
    ("decompose", "decompose"),
])
def test_stub_keyword_defaults_are_the_cpp_defaults(qualname, options):
    assert stub_keyword_defaults(qualname) == rigsolve.default_options(options)


def test_solver_docstrings_list_every_option_with_its_default():
    for obj, options in [(rigsolve.IkSolver, "ik_solver"), (rigsolve.solve_ccd, "ccd"),
                         (rigsolve.solve_fabrik, "fabrik"), (rigsolve.PoseFitter, "pose_fit"),
                         (rigsolve.fit_weights, "weight_fit"), (rigsolve.fit_transforms, "transform_fit"),
                         (rigsolve.decompose, "decompose")]:
        for name, default in rigsolve.default_options(options).items():
            assert f"{name} (" in obj.__doc__, f"{obj.__name__}: option {name} undocumented"
            if default is not None:
                assert f"default {default!r}" in obj.__doc__, f"{obj.__name__}: {name}'s default not shown"
