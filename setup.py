"""Build hook only (metadata lives in pyproject.toml): copy the task registry, which the repository keeps at
the top level (``tasks/*.json``, and the challenge rounds' files ``tasks/challenges/*.json``), into the
built package as ``evl_bench/tasks/`` so that a wheel or a non-editable ``pip install`` carries it
(``evl_bench.env.tasks.tasks_dir`` looks there)."""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py


class BuildPyWithTasks(build_py):
    def run(self) -> None:
        super().run()
        out = Path(self.build_lib) / "evl_bench" / "tasks"
        out.mkdir(parents=True, exist_ok=True)
        src = Path(__file__).parent / "tasks"
        for task in sorted([*src.glob("*.json"), *src.glob("challenges/*.json")]):
            (out / task.relative_to(src)).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(task, out / task.relative_to(src))


setup(cmdclass={"build_py": BuildPyWithTasks})
