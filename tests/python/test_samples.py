"""The shared glTF samples (../shared/data/gltf): read, pose, skin, compare with numpy, write back.

Skipped with a message when the folder is absent (see conftest.gltf_samples).
"""

import numpy as np
import pytest

import numpy_reference as ref
import rigsolve

SAMPLES = {
    # name: (file, joints in the skin, skinned vertices)
    "SimpleSkin": ("glTF/SimpleSkin.gltf", 2, 10),
    "RiggedSimple": ("glTF-Binary/RiggedSimple.glb", 2, 96),
    "RiggedFigure": ("glTF-Binary/RiggedFigure.glb", 19, 370),
    "CesiumMan": ("glTF-Binary/CesiumMan.glb", 19, 3273),
}


@pytest.mark.parametrize("name", sorted(SAMPLES))
def test_sample(name, gltf_samples, out_dir):
    file, joints, vertices = SAMPLES[name]
    path = gltf_samples / name / file
    if not path.exists():
        pytest.skip(f"{path} not found")
    doc = rigsolve.read_gltf(path)
    skin = doc.skins[0]
    skeleton = skin.skeleton
    assert len(skin.joint_of_slot) == joints
    assert skeleton.num_joints >= joints  # plus the non-joint ancestors
    prim = doc.meshes[0].primitives[0]
    assert prim.num_vertices == vertices
    assert prim.joint_indices.max() < skeleton.num_joints
    if name == "RiggedFigure":
        assert any(d.code == "WEIGHTS_NON_NORMALIZED" for d in doc.diagnostics)

    anim = doc.animations[0]
    t = 0.5 * (anim.start_time + anim.end_time)
    pose = anim.sample(skeleton, t)
    np.testing.assert_allclose(np.linalg.norm(pose.rotations, axis=1), 1, atol=1e-6)
    model = rigsolve.forward_kinematics(skeleton, pose)
    np.testing.assert_allclose(model, ref.forward_kinematics(skeleton.parents, pose.translations, pose.rotations,
                                                             pose.scales), atol=1e-9)
    skinning = rigsolve.skinning_matrices(skeleton, pose)
    w = prim.joint_weights / prim.joint_weights.sum(axis=1, keepdims=True)  # RiggedFigure's are not normalised
    lbs = rigsolve.skin_lbs(skinning, prim.positions, prim.joint_indices, w)
    scale = np.abs(lbs).max()
    np.testing.assert_allclose(lbs, ref.lbs(skinning, prim.positions, prim.joint_indices, w), atol=1e-9 * scale)
    dqs = rigsolve.skin_dqs(skinning, prim.positions, prim.joint_indices, w)
    assert np.isfinite(dqs).all()
    # The two methods agree roughly (they differ only where joints bend) ...
    assert np.abs(dqs - lbs).max() < 0.25 * scale
    # ... and float32 matches float64 to float precision.
    lbs32 = rigsolve.skin_lbs(skinning, prim.positions.astype(np.float32), prim.joint_indices, w)
    np.testing.assert_allclose(lbs32, lbs, atol=1e-5 * scale)

    # Written back and read again: the same posed mesh.
    written = out_dir / f"python_{name}.glb"
    if name == "RiggedFigure":
        # Its weights break glTF's sum-to-one rule: written renormalised, with a warning and a diagnostic.
        with pytest.warns(UserWarning, match="WEIGHTS_RENORMALISED"):
            notes = rigsolve.write_glb(written, doc)
        assert [d.code for d in notes] == ["WEIGHTS_RENORMALISED"]
    else:
        assert rigsolve.write_glb(written, doc) == []
    back = rigsolve.read_gltf(written)
    b_skel = back.skins[0].skeleton
    b_prim = back.meshes[0].primitives[0]
    b_pose = back.animations[0].sample(b_skel, t)
    b_w = b_prim.joint_weights / b_prim.joint_weights.sum(axis=1, keepdims=True)
    b_lbs = rigsolve.skin_lbs(rigsolve.skinning_matrices(b_skel, b_pose), b_prim.positions, b_prim.joint_indices, b_w)
    np.testing.assert_allclose(b_lbs, lbs, atol=1e-5 * scale)
