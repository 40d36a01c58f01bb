"""pytest configuration: where the glTF samples are, where written files go, and which rigsolve is tested.

CTest runs this suite with PYTHONPATH set to the build tree's python/ folder, RIGSOLVE_TEST_OUTPUT set
to a folder the Khronos validator checks afterwards, and RIGSOLVE_GLTF_SAMPLES set to the shared assets.
"""

import os
import pathlib

import numpy as np
import pytest

import rigsolve

HERE = pathlib.Path(__file__).resolve().parent


def pytest_report_header(config):
    return f"rigsolve {rigsolve.__version__} from {pathlib.Path(rigsolve.__file__).parent}"


@pytest.fixture(scope="session")
def gltf_samples():
    """The shared glTF sample folder; tests that need it are skipped with a message when it is absent."""
    root = pathlib.Path(os.environ.get("RIGSOLVE_GLTF_SAMPLES", HERE.parents[2] / "shared" / "data" / "gltf"))
    if not root.is_dir():
        pytest.skip(f"glTF samples not found at {root} (set RIGSOLVE_GLTF_SAMPLES)")
    return root


@pytest.fixture(scope="session")
def out_dir(tmp_path_factory):
    """Where tests write .glb files: RIGSOLVE_TEST_OUTPUT (validated by CTest afterwards) or a temp dir."""
    env = os.environ.get("RIGSOLVE_TEST_OUTPUT")
    path = pathlib.Path(env) if env else tmp_path_factory.mktemp("glb")
    path.mkdir(parents=True, exist_ok=True)
    return path


@pytest.fixture
def rng():
    return np.random.default_rng(20240607)


@pytest.fixture(scope="session")
def character():
    return rigsolve.sample_character(num_bones=4, segments=12, rings_per_bone=4)
