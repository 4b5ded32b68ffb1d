"""The venv is the lock: every direct dependency is installed at exactly the locked version.

``make test-latest`` installs the newest releases the bounds allow, so it skips the equality check
(``EOMARL_SKIP_LOCK_CHECK=1``); the lock's completeness is checked there too.
"""

import os
import re
import tomllib
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]
LOCK = ROOT / "requirements" / "lock.txt"


def _locked() -> dict[str, str]:
    pins = {}
    for line in LOCK.read_text().splitlines():
        m = re.match(r"^([A-Za-z0-9_.\-]+)==([^\s\\;]+)", line)
        if m:
            pins[canonicalize_name(m.group(1))] = m.group(2)
    return pins


def _direct() -> list[Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = project["dependencies"] + project["optional-dependencies"]["dev"]
    return [Requirement(r) for r in reqs]


def test_lock_pins_every_direct_dependency_within_its_bounds_with_hashes():
    pins = _locked()
    for req in _direct():
        name = canonicalize_name(req.name)
        assert name in pins, f"{req.name} is in pyproject.toml but not in {LOCK.name}: run `make lock`"
        assert req.specifier.contains(pins[name], prereleases=True), f"{name}=={pins[name]} violates {req}"
    for block in re.split(r"\n(?=[a-z0-9])", LOCK.read_text()):
        if "==" in block.split("\n", 1)[0]:
            assert "--hash=sha256:" in block, f"lock entry without a hash: {block.splitlines()[0]}"
    assert pins["torch"].startswith("2.13.0"), "torch must stay the CPU build 2.13.0 (constraints.txt)"


@pytest.mark.skipif(os.environ.get("EOMARL_SKIP_LOCK_CHECK") == "1", reason="make test-latest: drift on purpose")
def test_installed_direct_dependencies_equal_the_lock():
    pins = _locked()
    wrong = []
    for req in _direct():
        name = canonicalize_name(req.name)
        try:
            have = version(req.name)
        except PackageNotFoundError:
            wrong.append(f"{name}: not installed (lock {pins.get(name)})")
            continue
        if have != pins.get(name):
            wrong.append(f"{name}: installed {have}, lock {pins.get(name)}")
    assert not wrong, "the venv diverged from requirements/lock.txt (rm -r .venv && make venv):\n" + "\n".join(wrong)
