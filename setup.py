"""The package layout, which pyproject.toml cannot state: one import name, ``telecosim``, whose parts are the
repository's top-level folders (``fmus/`` is ``telecosim.fmus``, ...). Every folder below a part is a package
(regular or namespace: the unit folders hold data and, for Python units, their module)."""
from setuptools import find_namespace_packages, setup

PARTS = {"telecosim": "telecosim", "telecosim.fmus": "fmus", "telecosim.models": "models",
         "telecosim.orchestrator": "orchestrator", "telecosim.scenarios": "scenarios"}
packages = [name for name in PARTS if name != "telecosim"] + ["telecosim"]
for name, folder in PARTS.items():
    if name != "telecosim":
        packages += [f"{name}.{sub}" for sub in find_namespace_packages(folder, exclude=["*__pycache__*"])]

setup(packages=packages, package_dir=PARTS)
