"""glTF documents: the sample character, building documents from numpy, and .glb round trips.

Every .glb written here goes to the output folder that CTest runs the Khronos validator over.
"""

import numpy as np
import pytest

import rigsolve
from helpers import random_parents, random_trs


def assert_skeletons_close(a, b, atol=1e-6):
    assert a.names == b.names
    np.testing.assert_array_equal(a.parents, b.parents)
    np.testing.assert_allclose(a.rest_translations, b.rest_translations, atol=atol)
    np.testing.assert_allclose(np.abs(np.sum(a.rest_rotations * b.rest_rotations, axis=1)), 1, atol=atol)
    np.testing.assert_allclose(a.rest_scales, b.rest_scales, atol=atol)
    np.testing.assert_allclose(a.inverse_binds, b.inverse_binds, atol=atol)


def test_sample_character_contents():
    doc = rigsolve.sample_character(num_bones=3, segments=16, rings_per_bone=8)
    assert len(doc.skins) == 1 and len(doc.meshes) == 1 and len(doc.animations) == 1
    skeleton = doc.skins[0].skeleton
    assert skeleton.names == ["bone_0", "bone_1", "bone_2"]
    np.testing.assert_array_equal(skeleton.parents, [-1, 0, 1])
    mesh = doc.meshes[0]
    assert mesh.skin == 0 and len(mesh.primitives) == 1
    prim = mesh.primitives[0]
    rings = 8 * 3 + 1
    assert prim.num_vertices == (rings + 2) * 16 + 2
    assert prim.positions.dtype == np.float64 and prim.positions.flags.c_contiguous
    assert prim.faces.dtype == np.int32 and prim.faces.shape == (2 * 16 * (rings - 1) + 2 * 16, 3)
    assert prim.joint_indices.dtype == np.uint16 and prim.joint_weights.dtype == np.float32
    np.testing.assert_allclose(prim.joint_weights.sum(axis=1), 1, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(prim.normals, axis=1), 1, atol=1e-12)
    assert doc.animations[0].name == "bend"
    np.testing.assert_allclose(prim.dense_weights(3).sum(axis=1), 1, atol=1e-6)
    with pytest.raises(ValueError, match="num_bones"):
        rigsolve.sample_character(num_bones=0)


def test_round_trip_sample_character(out_dir, character):
    path = out_dir / "python_sample_character.glb"
    rigsolve.write_glb(path, character)  # os.PathLike
    back = rigsolve.read_gltf(str(path))
    assert_skeletons_close(back.skins[0].skeleton, character.skins[0].skeleton)
    a, b = character.meshes[0].primitives[0], back.meshes[0].primitives[0]
    np.testing.assert_allclose(b.positions, a.positions, atol=1e-6)  # float32 in the file
    np.testing.assert_allclose(b.normals, a.normals, atol=1e-6)
    np.testing.assert_array_equal(b.faces, a.faces)
    np.testing.assert_allclose(b.dense_weights(4), a.dense_weights(4), atol=1e-6)
    skeleton = back.skins[0].skeleton
    for t in (0.0, 0.3, 0.75):
        pa = character.animations[0].sample(character.skins[0].skeleton, t)
        pb = back.animations[0].sample(skeleton, t)
        np.testing.assert_allclose(rigsolve.forward_kinematics(skeleton, pb),
                                   rigsolve.forward_kinematics(character.skins[0].skeleton, pa), atol=1e-5)
    # The same bytes in memory, and read back from memory.
    data = rigsolve.write_glb_bytes(character)
    assert data == path.read_bytes()
    assert data[:4] == b"glTF"
    again = rigsolve.read_gltf_bytes(data)
    np.testing.assert_array_equal(again.meshes[0].primitives[0].positions, b.positions)


def build_document(rng):
    j = 6
    parents = random_parents(rng, j)
    t, q, s = random_trs(rng, j, uniform=True)
    skeleton = rigsolve.Skeleton([f"j{i}" for i in range(j)], parents, t, q, s)
    v = 30
    positions = rng.normal(size=(v, 3))
    faces = rng.integers(0, v, size=(20, 3))
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])]
    dense = rng.uniform(size=(v, j))
    idx, w = rigsolve.sparse_weights(dense, 4)
    prim = rigsolve.MeshPrimitive(positions, faces=faces, joint_indices=idx, joint_weights=w)
    times = [0.0, 0.5, 1.0]
    poses = [rigsolve.Pose(*random_trs(rng, j, uniform=True)) for _ in times]
    anim = rigsolve.Animation.from_poses(skeleton, times, poses, name="random")
    doc = rigsolve.GltfDocument(
        skins=[rigsolve.Skin("rig", skeleton)],
        meshes=[rigsolve.Mesh("body", 0, [prim])],
        animations=[anim],
    )
    return doc, poses


def test_round_trip_document_built_from_numpy(rng, out_dir):
    doc, poses = build_document(rng)
    assert repr(doc) == "GltfDocument(1 skin, 1 mesh, 1 animation, 0 diagnostics)"
    path = out_dir / "python_built_from_numpy.glb"
    rigsolve.write_glb(path, doc, generator="rigsolve pytest")
    back = rigsolve.read_gltf(path)
    assert b"rigsolve pytest" in path.read_bytes()
    skeleton = back.skins[0].skeleton
    assert_skeletons_close(skeleton, doc.skins[0].skeleton, atol=1e-5)
    a, b = doc.meshes[0].primitives[0], back.meshes[0].primitives[0]
    assert b.normals is None
    np.testing.assert_allclose(b.positions, a.positions, atol=1e-6)
    np.testing.assert_array_equal(b.faces, a.faces)
    np.testing.assert_allclose(b.dense_weights(6), a.dense_weights(6), atol=1e-6)
    for t, pose in zip([0.0, 0.5, 1.0], poses):
        np.testing.assert_allclose(rigsolve.forward_kinematics(skeleton, back.animations[0].sample(skeleton, t)),
                                   rigsolve.forward_kinematics(skeleton, pose), atol=1e-5)


def test_documents_are_edited_in_place(rng, character, out_dir):
    doc, _ = build_document(rng)
    prim = doc.meshes[0].primitives[0]
    prim.positions[0] = [10, 20, 30]  # the stored array, not a copy
    assert doc.meshes[0].primitives[0].positions[0, 2] == 30
    doc.meshes[0].name = "renamed"
    assert doc.meshes[0].name == "renamed"
    static = rigsolve.MeshPrimitive(np.eye(3), faces=[[0, 1, 2]])
    doc.meshes.append(rigsolve.Mesh("static", -1, [static]))
    assert len(doc.meshes) == 2
    path = out_dir / "python_edited.glb"
    rigsolve.write_glb(path, doc)
    back = rigsolve.read_gltf(path)
    assert back.meshes[0].name == "renamed"
    assert back.num_static_meshes == 1  # the reader counts static meshes without reading them
    np.testing.assert_allclose(back.meshes[0].primitives[0].positions[0], [10, 20, 30], atol=1e-5)


def test_primitive_setters_canonicalise():
    prim = rigsolve.MeshPrimitive(np.zeros((3, 3), np.float32), faces=np.array([[0, 1, 2]], np.uint64))
    assert prim.positions.dtype == np.float64 and prim.faces.dtype == np.int32
    prim.joint_indices = np.zeros((3, 2), np.int64)
    prim.joint_weights = np.ones((3, 2))
    assert prim.joint_indices.dtype == np.uint16 and prim.joint_weights.dtype == np.float32
    same = np.zeros((4, 3))
    prim.positions = same
    assert prim.positions is same  # already canonical: kept, not copied
    with pytest.raises(ValueError, match=r"positions: expected shape \(V, 3\)"):
        prim.positions = np.zeros((3, 2))
    with pytest.raises(TypeError, match="faces: expected integers"):
        prim.faces = np.zeros((1, 3))
    with pytest.raises(ValueError, match="faces"):
        prim.faces = [[0, 1, -2]]
    with pytest.raises(ValueError, match=r"outside \[0, 65535\]"):
        prim.joint_indices = [[70000, 0]]


def test_write_errors(rng, tmp_path):
    doc, _ = build_document(rng)
    doc.meshes[0].primitives[0].joint_weights = None
    with pytest.raises(ValueError, match="together"):
        rigsolve.write_glb(tmp_path / "x.glb", doc)
    doc, _ = build_document(rng)
    doc.meshes[0].primitives[0].joint_weights[:] = 0
    with pytest.raises(ValueError):  # a skinned vertex whose weights are all zero
        rigsolve.write_glb_bytes(doc)
    doc, _ = build_document(rng)
    doc.meshes[0].skin = 3
    with pytest.raises(ValueError):  # out_of_range -> ValueError
        rigsolve.write_glb_bytes(doc)
    doc, _ = build_document(rng)
    doc.meshes.append("not a mesh")
    with pytest.raises(TypeError, match=r"meshes\[1\]: expected a rigsolve.Mesh, got str"):
        rigsolve.write_glb_bytes(doc)
    doc, _ = build_document(rng)
    with pytest.raises(ValueError, match="influence_sets"):
        rigsolve.write_glb_bytes(doc, influence_sets=0)
    with pytest.raises(RuntimeError):  # io_error: the OS refuses the write
        rigsolve.write_glb(tmp_path / "missing_dir" / "x.glb", doc)
    assert not list(tmp_path.glob("*.glb"))


def test_read_errors(tmp_path):
    missing = tmp_path / "nope.glb"
    with pytest.raises(RuntimeError, match="nope.glb: no such file"):
        rigsolve.read_gltf(missing)
    with pytest.raises((RuntimeError, ValueError)):
        rigsolve.read_gltf_bytes(b"glTF\x02\x00\x00\x00garbage")
    bad = tmp_path / "bad.gltf"
    bad.write_text("{not json")
    with pytest.raises((RuntimeError, ValueError), match="bad.gltf"):
        rigsolve.read_gltf(bad)
