"""The wheel's bundled data: build_py copies the folders of pyproject.toml's
[tool.quadformation.wheel-data] into the build as quadformation/_data/<folder>. Everything
else about the package is in pyproject.toml."""

import shutil
import tomllib
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent


def wheel_data() -> dict[str, list[str]]:
    """Top-level folder -> file patterns, from pyproject.toml."""
    with open(ROOT / "pyproject.toml", "rb") as f:
        return tomllib.load(f)["tool"]["quadformation"]["wheel-data"]


class BuildPyWithData(build_py):
    """build_py, then the bundled data copied in; not for an editable install, which reads
    the checkout's own folders."""

    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return
        for folder, patterns in wheel_data().items():
            dest = Path(self.build_lib, "quadformation", "_data", folder)
            dest.mkdir(parents=True, exist_ok=True)
            for pattern in patterns:
                for path in sorted((ROOT / folder).glob(pattern)):
                    shutil.copy2(path, dest / path.name)


setup(cmdclass={"build_py": BuildPyWithData})
