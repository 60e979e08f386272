"""Map the import name ``gelloforce.<layer>`` to the repository's top-level folders.

pyproject.toml holds everything else; only this mapping needs code, because setuptools
has to list every subpackage of every folder under its new name.
"""

from setuptools import find_packages, setup

#: Top-level folders that install as ``gelloforce.<folder>``.
LAYERS = ("app", "control", "sim", "learning", "studies", "frontend", "episode")

package_dir = {"gelloforce": "gelloforce"}
packages = ["gelloforce"]
for layer in LAYERS:
    package_dir[f"gelloforce.{layer}"] = layer
    packages += [f"gelloforce.{layer}"]
    packages += [f"gelloforce.{layer}.{sub}" for sub in find_packages(layer)]

setup(package_dir=package_dir, packages=packages)
