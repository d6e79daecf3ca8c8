"""Fixtures shared by the test modules (no test module imports another).

- ``load_script``: a script of the repository that is not a package module (``benchmarks/...``,
  ``scripts/...``) loaded as a module, once per session, so that its pure parts can be tested.
- ``make_record``: a valid, finished ``EpisodeRecord`` of ``evl/FixedSteps-v0`` val, any field
  overridden by keyword (``make_record(3, agent="bounce", task_hash=h)``); it passes the record-level
  cheap checks (``evl_bench.scoring.checks``: metrics and counts equal the curve's last point).
- ``rl_test_backbone``: the RL tests' F_t backbone, an untrained default-arch one (``random_backbone``,
  made once per session from seed 0), set as ``$EVL_RL_BACKBONE``, with one torch thread (the RL test
  modules use it for every test: ``pytestmark = pytest.mark.usefixtures("rl_test_backbone")``).

``tests/`` and ``tests/plugins/`` go on ``sys.path`` here, once: the fake environments (``fake_env``,
``rl_fake_env``) and the test plugins are imported by name, also by the runner's worker processes.
"""

from __future__ import annotations

import hashlib
import importlib.util
import sys
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

from evl_bench.runner.records import EpisodeRecord

TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent
for _path in (TESTS / "plugins", TESTS):
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))
_SCRIPTS: dict[str, ModuleType] = {}


def _load_script(relpath: str) -> ModuleType:
    if relpath not in _SCRIPTS:
        path = REPO / relpath
        name = "script_" + relpath.removesuffix(".py").replace("/", "_")
        spec = importlib.util.spec_from_file_location(name, path)
        if spec is None or spec.loader is None:
            raise ImportError(f"cannot load {path} as a module")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module  # dataclasses look their module up
        spec.loader.exec_module(module)
        _SCRIPTS[relpath] = module
    return _SCRIPTS[relpath]


@pytest.fixture(scope="session")
def load_script() -> Callable[[str], ModuleType]:
    """``load_script("benchmarks/analyses/coverage.py")`` -> the script as a module (loaded once)."""
    return _load_script


#: A made-up agent identity (records schema 2 needs one).
IDENTITY = {"name": "a", "version": "1.0", "sha256": "sha256:" + "0" * 64, "source": "file"}


def _record(episode: int = 0, **fields: Any) -> EpisodeRecord:
    base: dict[str, Any] = dict(
        task_id="evl/FixedSteps-v0", task_hash="h1", split="val", agent="a", episode=episode
    )
    base.update(metrics={"miou": 0.5, "acc": 0.75, "miou_top10": 0.5}, n_annotations=3, n_steps=10)
    base.update(curve=[{"step": 0, "n_ann": 0, "n_coll": 0, "miou": 0.1, "acc": 0.2},
                       {"step": 10, "n_ann": 3, "n_coll": 0, "miou": 0.5, "acc": 0.75}])  # fmt: skip
    name = fields.get("agent", "a")  # one made-up code hash per agent: the checks compare them
    base.update(
        agent_identity=dict(IDENTITY, name=name, sha256="sha256:" + hashlib.sha256(name.encode()).hexdigest())
    )
    # a trajectory that gives the counts and the curve: three annotations, then seven moves
    base.update(actions=[5, 5, 5] + [0] * 7, poses=[[0.0, 0.0, 0.0]] * 10, start_pose=[0.0, 0.0, 0.0],
                annotated_steps=[1, 2, 3], collected_steps=[])  # fmt: skip
    base.update(fields)
    return EpisodeRecord(**base)


@pytest.fixture
def make_record() -> Callable[..., EpisodeRecord]:
    """``make_record(episode=0, **fields)`` -> an ok EpisodeRecord (see the module docstring)."""
    return _record


@pytest.fixture(scope="session")
def random_backbone(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An untrained default-arch F_t backbone file (the tests do not depend on the shipped weights)."""
    import torch

    from evl_bench.rl import features as feat

    torch.manual_seed(0)
    return feat.save_backbone(feat.ResNetBackbone(), tmp_path_factory.mktemp("bb") / "random.pt")


@pytest.fixture
def rl_test_backbone(monkeypatch: pytest.MonkeyPatch, random_backbone: Path) -> Path:
    """One torch thread and ``random_backbone`` as the default F_t backbone, for one test."""
    import torch

    torch.set_num_threads(1)
    monkeypatch.setenv("EVL_RL_BACKBONE", str(random_backbone))
    return random_backbone
