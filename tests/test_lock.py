"""requirements.lock (what scripts/setup.sh and CI install) agrees with pyproject.toml's ranges and extras."""

from __future__ import annotations

import tomllib

import pytest

from tests.conftest import REPO


@pytest.fixture(scope="module")
def check(load_script):
    return load_script("scripts/check_lock.py")


@pytest.fixture(scope="module")
def pyproject():
    return tomllib.loads((REPO / "pyproject.toml").read_text())


def test_the_committed_lock_agrees_with_pyproject(check, pyproject):
    assert check.problems(pyproject, (REPO / "requirements.lock").read_text()) == []


def test_setup_and_ci_install_from_the_lock():
    setup = (REPO / "scripts" / "setup.sh").read_text()
    assert "--require-hashes" in setup and "-r requirements.lock" in setup
    assert "--no-deps" in setup and "-e ." in setup
    assert "scripts/setup.sh" in (REPO / ".ci" / "run").read_text()


H = "    --hash=sha256:" + "ab" * 32


def _lock(*lines: str, python: str = "3.11") -> str:
    return f"# python: {python}\n" + "\n".join(f"{line} \\\n{H}" for line in lines) + "\n"


PROJECT = {
    "project": {
        "requires-python": ">=3.11",
        "dependencies": ["numpy>=2.0.2", "torch>=2.8", "opencv-python>=4.10"],
        "optional-dependencies": {"dev": ["pytest>=9", "tomli; python_version < '3.11'"]},
    },
    "build-system": {"requires": ["setuptools>=77"]},
}
GOOD = ("numpy==2.4.6", "torch==2.13.0+cpu", "opencv-python==5.1.0.95", "pytest==9.2.0", "setuptools==84.2.1")


def test_a_lock_that_fits_passes_and_markers_that_do_not_apply_are_skipped(check):
    assert check.problems(PROJECT, _lock(*GOOD)) == []


@pytest.mark.parametrize(
    ("change", "problem"),
    [
        (("numpy==2.4.6", "numpy==1.26.4"), "numpy>=2.0.2 (dependencies): requirements.lock has 1.26.4"),
        (("pytest==9.2.0", "pluggy==1.7.0"), "pytest>=9 (extra 'dev') is not in requirements.lock"),
        (("torch==2.13.0+cpu", "torch==2.13.0"), "torch==2.13.0 is not a CPU build"),
        (("pytest==9.2.0", "pytest==9.2.0\nnvidia-cudnn-cu13==9.1.0"), "CUDA package nvidia-cudnn-cu13"),
        (("pytest==9.2.0", "pytest==9.2.0\nopencv-python-headless==5.1.0.95"), "2 OpenCV packages"),
        (
            ("setuptools==84.2.1", "setuptools==69.0.0"),
            "setuptools>=77 (build-system): requirements.lock has",
        ),
    ],
)
def test_each_disagreement_is_reported(check, change, problem):
    lines = [change[1] if line == change[0] else line for line in GOOD]
    found = check.problems(PROJECT, _lock(*lines))
    assert any(problem in p for p in found), found


def test_an_unhashed_entry_and_a_lock_for_another_python_are_reported(check):
    bare = _lock(*GOOD) + "rich==15.0.0\n"
    assert any("rich==15.0.0 has no --hash" in p for p in check.problems(PROJECT, bare))
    old = check.problems(PROJECT, _lock(*GOOD, python="3.10"))
    assert any("for Python 3.10, outside requires-python" in p for p in old)
