"""What a plain ``pip install`` (not editable) carries: every file of the package's parts that is not Python
(the units' declarations and C sources, the native maths' C++, the URDF, the scenarios) matches a pattern of
pyproject.toml's package-data; a file that does not is missing from an installed telecosim (a robot run then
fails to build its units)."""
import fnmatch
import subprocess
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PARTS = ("telecosim", "fmus", "models", "orchestrator", "scenarios")     # setup.py's PARTS


def tracked_data_files() -> list[str]:
    listing = subprocess.run(["git", "ls-files", *PARTS], cwd=ROOT, capture_output=True, text=True,
                             encoding="utf-8", check=True).stdout.split()
    return [f for f in listing if not f.endswith(".py")]


def test_every_data_file_of_the_parts_is_package_data():
    patterns = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["setuptools"][
        "package-data"]["*"]
    files = tracked_data_files()
    assert any(f.endswith(".cpp") for f in files) and any(f.endswith(".yaml") for f in files)
    missing = [f for f in files if not any(fnmatch.fnmatch(Path(f).name, p) for p in patterns)]
    assert not missing, f"not in pyproject.toml's package-data, so not installed by pip: {missing}"
