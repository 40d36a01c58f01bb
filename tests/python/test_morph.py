"""Morph targets from Python: what the reader exposes (displacements, default weights, names, weight
channels), skinning with them against the spec-only evaluator (tests/io/gltf_reference.py), write_glb
round trips and edits, gather_skinned_meshes and a pose fit whose character has a morph."""

import os
import sys

import numpy as np
import pytest

import rigsolve

sys.dont_write_bytecode = True
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "io"))
import gltf_reference as ref  # noqa: E402
import morph_samples  # noqa: E402

REL_TOL = 1e-5


@pytest.fixture(scope="module")
def samples(tmp_path_factory):
    folder = tmp_path_factory.mktemp("morph")
    return {os.path.basename(p): p for p in morph_samples.generate(str(folder))}


def posed(doc, t, animation=0):
    """Every skinned primitive of doc at time t through rigsolve.skin with its morph, concatenated."""
    skin = doc.skins[0]
    anim = doc.animations[animation] if doc.animations and t is not None else None
    pose = anim.sample(skin.skeleton, t) if anim is not None else skin.skeleton.rest_pose()
    matrices = rigsolve.skinning_matrices(skin.skeleton, pose)
    out = []
    for mesh in doc.meshes:
        weights = mesh.morph_weights if anim is None else anim.sample_morph_weights(mesh.source_node, t, mesh.morph_weights)
        for prim in mesh.primitives:
            out.append(rigsolve.skin("lbs", matrices, prim.positions, prim.joint_indices, prim.joint_weights,
                                     morph_positions=prim.morph_positions, morph_weights=weights, reference=True))
    return np.concatenate(out)


def close_to_reference(got, path, t):
    expected = ref.posed_vertices(path, t, 0)
    diagonal = np.linalg.norm(expected.max(0) - expected.min(0))
    return np.abs(got - expected).max() <= REL_TOL * diagonal


def test_reader_exposes_targets_weights_and_names(samples):
    doc = rigsolve.read_gltf(samples["morph_node_weights.glb"])
    mesh = doc.meshes[0]
    prim = mesh.primitives[0]
    assert mesh.morph_weights.dtype == np.float64 and mesh.morph_weights.shape == (3,)
    assert mesh.morph_target_names == ["bulge", "shear", "ripple"]
    v = prim.num_vertices
    assert prim.morph_positions.shape == (3, v, 3) and prim.morph_normals.shape == (3, v, 3)
    assert not np.any(prim.morph_normals[1])  # "shear" has no NORMAL: zeros
    g = ref.load(samples["morph_node_weights.glb"])
    node = g.get("nodes")[mesh.source_node]
    np.testing.assert_allclose(mesh.morph_weights, node["weights"], rtol=0, atol=1e-7)


@pytest.mark.parametrize("name", ["morph_linear.glb", "morph_step.glb", "morph_cubic.gltf", "morph_two_primitives.glb",
                                  "morph_sparse.glb", "morph_mesh_weights.glb", "morph_static.glb"])
def test_skinning_with_morph_matches_the_spec_evaluator(samples, name):
    path = samples[name]
    doc = rigsolve.read_gltf(path)
    times = [None] if not doc.animations else [None, 0.1, 0.5, 0.8, 1.3, 2.5, 3.0]
    for t in times:
        assert close_to_reference(posed(doc, t), path, t), f"{name} t={t}"


def test_sample_morph_weights_against_the_spec_evaluator(samples):
    path = samples["morph_cubic.glb"]
    doc = rigsolve.read_gltf(path)
    g = ref.load(path)
    mesh = doc.meshes[0]
    (channel,) = doc.animations[0].morph_channels
    assert channel.target == mesh.source_node and channel.num_weights == 3 and channel.interpolation == "cubicspline"
    assert channel.values.shape == (3 * len(channel.times), 3)
    for t in [0.0, 0.5, 0.77, 1.6, 2.5, 9.0]:
        got = doc.animations[0].sample_morph_weights(mesh.source_node, t)
        np.testing.assert_allclose(got, ref.morph_weights(g, t, 0)[mesh.source_node], rtol=0, atol=1e-6)
    # No channel on another node: the defaults come back (a copy), or None.
    defaults = np.array([0.1, 0.2, 0.3])
    got = doc.animations[0].sample_morph_weights(mesh.source_node + 100, 1.0, defaults)
    np.testing.assert_array_equal(got, defaults)
    assert got is not defaults
    assert doc.animations[0].sample_morph_weights(mesh.source_node + 100, 1.0) is None


def test_write_glb_keeps_morph_data_and_writes_edits(samples, tmp_path):
    doc = rigsolve.read_gltf(samples["morph_linear.glb"])
    same = tmp_path / "same.glb"
    assert rigsolve.write_glb(same, doc) == []
    back = rigsolve.read_gltf(same)
    for a, b in zip(doc.meshes[0].primitives, back.meshes[0].primitives):
        np.testing.assert_array_equal(a.morph_positions, b.morph_positions)
        np.testing.assert_array_equal(a.morph_normals, b.morph_normals)
    assert back.animations[0].morph_channels[0].values.tolist() == doc.animations[0].morph_channels[0].values.tolist()

    # New default weights and a changed displacement are written; the rest stays.
    doc.meshes[0].morph_weights = [0.5, -0.25, 1.0]
    doc.meshes[0].primitives[0].morph_positions[0, 3] += (0.01, 0.0, 0.0)
    edited = tmp_path / "edited.glb"
    assert rigsolve.write_glb(edited, doc) == []
    back = rigsolve.read_gltf(edited)
    np.testing.assert_allclose(back.meshes[0].morph_weights, [0.5, -0.25, 1.0], rtol=0, atol=1e-7)
    np.testing.assert_allclose(back.meshes[0].primitives[0].morph_positions, doc.meshes[0].primitives[0].morph_positions,
                               rtol=0, atol=1e-7)
    np.testing.assert_array_equal(back.meshes[0].primitives[0].morph_normals, doc.meshes[0].primitives[0].morph_normals)


def test_mesh_built_in_python_writes_its_targets(tmp_path, rng):
    positions = rng.normal(size=(6, 3))
    bulge = rng.normal(scale=0.1, size=(2, 6, 3))
    prim = rigsolve.MeshPrimitive(positions, faces=[[0, 1, 2], [3, 4, 5]], morph_positions=bulge)
    mesh = rigsolve.Mesh("prop", -1, [prim], morph_weights=[0.25, 0.0], morph_target_names=["a", "b"])
    doc = rigsolve.GltfDocument(meshes=[mesh])
    path = tmp_path / "prop.glb"
    rigsolve.write_glb(path, doc)
    g = ref.load(str(path))
    (gm,) = g.get("meshes")
    assert gm["extras"]["targetNames"] == ["a", "b"] and gm["weights"] == [0.25, 0.0]
    np.testing.assert_allclose(ref.read_accessor(g, gm["primitives"][0]["targets"][1]["POSITION"]), bulge[1], atol=1e-6)


def test_gathered_character_carries_the_morph(samples):
    doc = rigsolve.read_gltf(samples["morph_two_primitives.glb"])
    mesh = doc.meshes[0]
    gathered = rigsolve.gather_skinned_meshes(doc)
    v = gathered.rest.shape[0]
    assert gathered.morph_positions.shape == (3, v, 3)
    np.testing.assert_array_equal(gathered.morph_weights, mesh.morph_weights)
    expected = np.concatenate([p.morph_positions for p in mesh.primitives], axis=1)
    np.testing.assert_array_equal(gathered.morph_positions, expected)


def test_pose_fit_with_the_character_morph_recovers_the_frames(samples, rng):
    doc = rigsolve.read_gltf(samples["morph_mesh_weights.glb"])
    gathered = rigsolve.gather_skinned_meshes(doc)
    skeleton = doc.skins[0].skeleton
    shaped = rigsolve.apply_morph_targets(gathered.rest, gathered.morph_positions, gathered.morph_weights)
    assert np.abs(shaped - gathered.rest).max() > 1e-3  # the morph moves the character
    pose = skeleton.rest_pose()
    pose.rotations[2] = [0.0, 0.0, np.sin(0.3), np.cos(0.3)]
    frame = rigsolve.skin("lbs", rigsolve.skinning_matrices(skeleton, pose), shaped, gathered.joint_indices,
                          gathered.joint_weights, reference=True)
    with_morph = rigsolve.PoseFitter(skeleton, gathered.rest, gathered.joint_indices, gathered.joint_weights,
                                     morph_positions=gathered.morph_positions, morph_weights=gathered.morph_weights)
    without = rigsolve.PoseFitter(skeleton, gathered.rest, gathered.joint_indices, gathered.joint_weights)
    _, fitted = with_morph.fit([frame])
    _, plain = without.fit([frame])
    assert fitted.max_rmse_relative < 1e-6
    assert plain.max_rmse_relative > 100 * max(fitted.max_rmse_relative, 1e-9)


def test_morph_errors(rng):
    with pytest.raises(ValueError, match="morph_weights"):
        rigsolve.apply_morph_targets(np.zeros((4, 3)), np.zeros((2, 4, 3)), [1.0])
    with pytest.raises(ValueError, match="morph_displacements"):
        rigsolve.apply_morph_targets(np.zeros((4, 3)), np.zeros((2, 5, 3)), [1.0, 0.0])
    with pytest.raises(ValueError, match="NaN or Inf"):
        rigsolve.MeshPrimitive(np.zeros((3, 3)), morph_positions=np.full((1, 3, 3), np.nan))
    with pytest.raises(ValueError, match="together"):
        rigsolve.PoseFitter(*_tiny_character(), morph_positions=np.zeros((1, 3, 3)))


def _tiny_character():
    doc = rigsolve.sample_character(num_bones=2, segments=6, rings_per_bone=2)
    prim = doc.meshes[0].primitives[0]
    return doc.skins[0].skeleton, prim.positions, prim.joint_indices, prim.joint_weights
