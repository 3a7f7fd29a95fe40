"""The one build step pyproject.toml cannot declare: the wheel carries a copy of ``zoo_configs/`` (the rl-zoo YAML at
the checkout's top level, where rl-zoo3's users and the design card look for it) inside its package, as
``sb3_shiro/zoo_configs/``, so that an installed sb3-shiro finds its configs with no checkout around. An editable
install reads the checkout's folder instead (``sb3_shiro.zoo.CONFIG_DIR``)."""

from __future__ import annotations

import pathlib
import shutil

from setuptools import setup
from setuptools.command.build_py import build_py

ZOO_CONFIGS = pathlib.Path(__file__).resolve().parent / "zoo_configs"


class BuildWithZooConfigs(build_py):
    """setuptools' ``build_py``, then ``zoo_configs/*.yml`` copied into the built package."""

    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):  # an editable install reads the checkout itself
            return
        target = pathlib.Path(self.build_lib, "sb3_shiro", "zoo_configs")
        target.mkdir(parents=True, exist_ok=True)
        for path in sorted(ZOO_CONFIGS.glob("*.yml")):
            shutil.copy2(path, target / path.name)


setup(cmdclass={"build_py": BuildWithZooConfigs})
