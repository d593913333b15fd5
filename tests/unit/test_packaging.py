"""A wheel holds every package of the checkout: pyproject.toml lists packages by hand (the folders map onto one
namespace), so a folder with an __init__.py missing from the list would be absent from a non-editable install
while the editable one hides it."""
import tomllib
from pathlib import Path

from support.paths import ROOT


def test_every_package_folder_is_listed_in_pyproject():
    setup = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(setup["packages"])
    found = set()
    for name, folder in setup["package-dir"].items():
        for init in (ROOT / folder).rglob("__init__.py"):
            if "__pycache__" in init.parts:
                continue
            relative = init.parent.relative_to(ROOT / folder).parts
            found.add(".".join((name, *relative)))
    data_only = {p for p in listed if p.endswith(".reference_data")}   # a data folder, no __init__.py
    assert found == listed - data_only, f"missing: {sorted(found - listed)}, stale: {sorted(listed - data_only - found)}"
