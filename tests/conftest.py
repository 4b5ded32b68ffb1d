import atexit
import os
import shutil
import tempfile

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
# bundle signing keys of the test session: never the user's default key directory
os.environ["EOMARL_KEY_DIR"] = tempfile.mkdtemp(prefix="eomarl-test-keys-")
atexit.register(shutil.rmtree, os.environ["EOMARL_KEY_DIR"], True)
from ground.bundle_signing import generate_keypair  # noqa: E402

generate_keypair(os.environ["EOMARL_KEY_DIR"])  # the session's default key: every export signs with it

from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

_TRAIN_SCENARIO_TOML = """name = "{name}"
num_targets = {targets}
episode_duration_s = {duration_s}
[constellation]
kind = "cluster"
num_satellites = {satellites}
"""


@pytest.fixture(scope="session")
def tiny_scenario(tmp_path_factory) -> Path:
    """``cluster-tiny.toml``: 2 cluster satellites, 100 targets, 1200 s episodes (a run trains in about a second)."""
    path = tmp_path_factory.mktemp("scenario") / "cluster-tiny.toml"
    path.write_text(_TRAIN_SCENARIO_TOML.format(name="cluster-tiny", targets=100, duration_s=1200.0, satellites=2))
    return path


@pytest.fixture(scope="session")
def mini_scenario(tmp_path_factory) -> Path:
    """``cluster-mini.toml``: 4 cluster satellites, 200 targets, 1500 s episodes."""
    path = tmp_path_factory.mktemp("scenario") / "cluster-mini.toml"
    path.write_text(_TRAIN_SCENARIO_TOML.format(name="cluster-mini", targets=200, duration_s=1500.0, satellites=4))
    return path
