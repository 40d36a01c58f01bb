"""OBJ files and mesh sequences from Python: round trips, natural frame order, a skin's meshes gathered,
errors; and the fitting workflow end to end (pose a character, write OBJ frames, read them, fit)."""

import numpy as np
import pytest

import rigsolve


def test_obj_round_trip(tmp_path, rng):
    positions = rng.normal(size=(40, 3))
    faces = rng.integers(0, 40, size=(30, 3))
    path = tmp_path / "mesh.obj"
    rigsolve.write_obj(path, positions, faces, precision="exact", comment="made by\ntest_obj")
    text = path.read_text()
    assert text.startswith("# made by\n# test_obj\n")
    p, f = rigsolve.read_obj(path)
    assert p.dtype == np.float64 and p.shape == (40, 3) and f.dtype == np.int32 and f.shape == (30, 3)
    np.testing.assert_array_equal(p, positions)  # bit-exact
    np.testing.assert_array_equal(f, faces)
    rigsolve.write_obj(str(path), positions, faces)  # default precision: %.9g
    p, _ = rigsolve.read_obj(str(path))
    np.testing.assert_allclose(p, positions, rtol=5e-9, atol=1e-300)
    single = positions.astype(np.float32)
    rigsolve.write_obj(path, single, faces)  # float32 data survives %.9g exactly
    np.testing.assert_array_equal(rigsolve.read_obj(path)[0].astype(np.float32), single)


def test_obj_without_faces_and_polygons(tmp_path):
    path = tmp_path / "quad.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1 4//1\n")
    p, f = rigsolve.read_obj(path)
    np.testing.assert_array_equal(f, [[0, 1, 2], [0, 2, 3]])  # fan-triangulated
    rigsolve.write_obj(path, p)
    p2, f2 = rigsolve.read_obj(path)
    assert f2.shape == (0, 3)
    np.testing.assert_array_equal(p2, p)


def test_obj_errors(tmp_path):
    path = tmp_path / "bad.obj"
    path.write_text("v 1 2\n")
    with pytest.raises(RuntimeError, match=r"bad.obj:1: "):
        rigsolve.read_obj(path)
    path.write_text("v 0 0 0\nf 1 2 3\n")
    with pytest.raises(ValueError, match=r"bad.obj:2: "):
        rigsolve.read_obj(path)
    path.write_text("v 0 0 0\nv 1 0 0\n")
    with pytest.raises(ValueError, match="vertices"):
        rigsolve.read_obj(path, max_vertices=1)
    with pytest.raises(RuntimeError):
        rigsolve.read_obj(tmp_path / "missing.obj")
    with pytest.raises(ValueError, match=r"faces\[0, 2\] = 5 is not a vertex index"):
        rigsolve.write_obj(path, np.zeros((3, 3)), [[0, 1, 5]])
    with pytest.raises(ValueError, match=r"positions: expected shape \(V, 3\)"):
        rigsolve.write_obj(path, np.zeros((3, 2)))
    with pytest.raises(TypeError, match="faces: expected integers"):
        rigsolve.write_obj(path, np.zeros((3, 3)), [[0.0, 1.0, 2.0]])
    with pytest.raises(ValueError, match="precision: 'double'"):
        rigsolve.write_obj(path, np.zeros((3, 3)), precision="double")
    with pytest.raises(ValueError, match="NaN"):
        rigsolve.write_obj(path, np.full((3, 3), np.nan))


def test_mesh_sequence_natural_order(tmp_path, rng):
    frames = {n: rng.normal(size=(6, 3)) for n in (10, 2, 1)}
    for n, p in frames.items():
        rigsolve.write_obj(tmp_path / f"frame_{n}.obj", p, [[0, 1, 2]], precision="exact")
    files, stacked, faces = rigsolve.read_mesh_sequence(str(tmp_path / "frame_*.obj"))
    assert [f.rsplit("/", 1)[1] for f in files] == ["frame_1.obj", "frame_2.obj", "frame_10.obj"]
    assert stacked.shape == (3, 6, 3)
    np.testing.assert_array_equal(stacked[2], frames[10])
    np.testing.assert_array_equal(faces, [[0, 1, 2]])
    with pytest.raises(ValueError, match="6"):
        rigsolve.read_mesh_sequence(str(tmp_path / "frame_*.obj"), 7)
    with pytest.raises(ValueError, match="no file matches"):
        rigsolve.read_mesh_sequence(str(tmp_path / "scan_*.obj"))


def test_gather_skinned_meshes():
    doc = rigsolve.sample_character(num_bones=3, segments=8, rings_per_bone=3)
    prim = doc.meshes[0].primitives[0]
    s = rigsolve.gather_skinned_meshes(doc)
    np.testing.assert_array_equal(s.rest, prim.positions)
    np.testing.assert_array_equal(s.joint_indices, prim.joint_indices)
    np.testing.assert_array_equal(s.joint_weights, prim.joint_weights)
    np.testing.assert_array_equal(s.faces, prim.faces)
    assert s.parts == [{"mesh": 0, "primitive": 0, "first_vertex": 0, "num_vertices": len(prim.positions),
                        "document_first_vertex": 0}]
    assert s.document_vertices == len(prim.positions)
    with pytest.raises(ValueError):
        rigsolve.gather_skinned_meshes(doc, 3)


def test_pose_fit_from_obj_frames(tmp_path):
    """The weight-fitting scripts' workflow: frames on disk, read back in order, fitted."""
    doc = rigsolve.sample_character(num_bones=3, segments=8, rings_per_bone=3)
    skeleton = doc.skins[0].skeleton
    char = rigsolve.gather_skinned_meshes(doc)
    truth = [doc.animations[0].sample(skeleton, t) for t in (0.1, 0.3, 0.5)]
    for i, pose in enumerate(truth):
        posed = rigsolve.skin_lbs(rigsolve.skinning_matrices(skeleton, pose), char.rest, char.joint_indices,
                                  char.joint_weights)
        rigsolve.write_obj(tmp_path / f"f{i}.obj", posed, char.faces, precision="exact")
    _, frames, _ = rigsolve.read_mesh_sequence(str(tmp_path / "f*.obj"), len(char.rest))
    poses, report = rigsolve.PoseFitter(skeleton, char.rest, char.joint_indices, char.joint_weights).fit(frames)
    assert report.status == "converged" and report.rmse.max() < 1e-7
    for fitted, expected in zip(poses, truth):
        dots = np.clip(np.abs(np.sum(fitted.rotations * expected.rotations, axis=1)), 0, 1)
        assert (2 * np.arccos(dots)).max() < 1e-6
