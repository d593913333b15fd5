"""The Python packages a solid FMU needs, copied into its resources (`sphfsi fmu build --bundle`).

    package_closure(Path("tmp/site-packages"), Path("tmp/case.json"))   # -> that folder, filled

What is copied is what the solid imports when it runs, found by running it: a child process of this Python
imports the FMU's slave, builds the FMU's solid and steps it once, then lists every module it has loaded. Each
third-party top-level package (numpy, numba, llvmlite, scipy, pydantic, ...) is copied whole from its site
directory, with its wheel's vendored libraries (`numpy.libs`, ...); this project's modules are copied one by one
into a `sphfsi` package of the same layout as an installed one (an editable install keeps them in the checkout).
The standard library and the Python runtime are not copied: the FMU runs with the Python it was built with,
found at the same place or by the same soname (fmu/README.md).
"""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

from sphfsi.core.case import CaseError

BUNDLE_DIR = "site-packages"   # the folder in the FMU's resources (fmi2_guard.c: BUNDLE_DIR)

# build-time helpers of an environment that a running solid never needs
_SKIP = ("_distutils_hack", "__editable__", "pip", "setuptools", "pkg_resources", "_pytest", "pytest")

_PROBE = r"""
import json, sys, sysconfig
from sphfsi.core.case import validate_case
from sphfsi.solid_service.participant import SolidParticipant
import sphfsi.fmu.solid_slave, pythonfmu
with open(sys.argv[1]) as f:
    case = validate_case(json.load(f), sys.argv[1])
p = SolidParticipant(case, sys.argv[1])
p.initialise()
p.advance(1e-6)
sites = sorted({sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}, key=len, reverse=True)
modules = {name: getattr(m, "__file__", None) for name, m in list(sys.modules.items())}
print(json.dumps({"sites": sites, "modules": {k: v for k, v in modules.items() if v}}))
"""

def _loaded_modules(case_json: Path) -> dict:
    """Run the probe in a child of this Python: {"sites": [...], "modules": {name: file}}."""
    env = {**os.environ, "NUMBA_THREADING_LAYER": "omp"}   # as the FMU's script sets it
    run = subprocess.run([sys.executable, "-c", _PROBE, str(case_json)], capture_output=True, text=True, env=env,
                         timeout=900)
    if run.returncode != 0:
        last = (run.stderr.strip().splitlines() or ["no message"])[-1]
        raise CaseError(f"cannot bundle the FMU's packages: running the solid to find them failed: {last}")
    return json.loads(run.stdout.strip().splitlines()[-1])


def package_closure(dest: Path, case_json: Path) -> Path:
    """Fill `dest` with the packages the solid of `case_json` (the FMU's resolved case) imports (module
    docstring); returns dest."""
    found = _loaded_modules(case_json)
    sites = [Path(s) for s in found["sites"]]
    tops: set[Path] = set()
    own: dict[str, Path] = {}
    for name, file in found["modules"].items():
        path = Path(file)
        if name == "sphfsi" or name.startswith("sphfsi."):
            own[name] = path
            continue
        for site in sites:
            try:
                rel = path.relative_to(site)
            except ValueError:
                continue
            top = rel.parts[0]
            if not top.startswith(_SKIP):
                tops.add(site / top)
            break
    dest.mkdir(parents=True, exist_ok=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "tests")
    for top in sorted(tops):
        if top.is_dir():
            shutil.copytree(top, dest / top.name, ignore=ignore, dirs_exist_ok=True)
            vendored = top.parent / f"{top.name}.libs"   # a manylinux wheel's shared libraries
            if vendored.is_dir():
                shutil.copytree(vendored, dest / vendored.name, dirs_exist_ok=True)
        else:
            shutil.copy2(top, dest / top.name)
    for name, path in own.items():
        target = dest.joinpath(*name.split("."))
        target = target / "__init__.py" if path.name == "__init__.py" else target.with_suffix(".py")
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(path, target)
    # numba's compiled kernels are not carried: its cache index checks the source files' time stamps, which an
    # FMU's zip does not keep to the second; the first instance on a machine compiles them (about 30 s) into the
    # unpacked FMU's folders, later ones load them
    return dest


def size_of(folder: Path) -> int:
    """Bytes of every file under `folder`."""
    return sum(f.stat().st_size for f in folder.rglob("*") if f.is_file())
