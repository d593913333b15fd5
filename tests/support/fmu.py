"""Driving the solid FMU as the FMU tests do: one instance stepped through fmpy's FMI 2.0 wrapper, and the
in-process participant advanced in the same steps for reference; C hosts compiled and given an extracted FMU."""
import shutil
import subprocess
import sysconfig
import zipfile
from pathlib import Path

import fmpy
import pytest
import numpy as np
from fmpy.fmi2 import FMU2Slave

from sphfsi.core.case import load_case
from sphfsi.solid_service.participant import SolidParticipant
from support.paths import BAFFLE, PLATE

PLATE_SET = ["numerics.dx=0.005", "case.end_time=0.01"]
STEP, STEPS = 0.0005, 10


def reference(overrides, loads=None):
    """Probe values and interface kinematics of the in-process participant advanced in the FMU's steps (the plate,
    or with loads the baffle)."""
    case, _ = load_case(PLATE if loads is None else BAFFLE, overrides)
    p = SolidParticipant(case, "reference")
    p.initialise()
    probes, kin = [p.probe_values()], [p.interface_kinematics()]
    t = 0.0
    for _ in range(STEPS):
        if loads is not None:
            p.set_interface_loads(loads)
        t += STEP       # the communication points as the host makes them (Instance.step)
        p.advance(t)
        probes.append(p.probe_values())
        kin.append(p.interface_kinematics())
    return np.array(probes), kin


class Instance:
    """One FMU instance driven step by step through fmpy's FMI 2.0 wrapper."""

    def __init__(self, path, name, start=None):
        self.md = fmpy.read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=fmpy.extract(str(path)),
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(loggingOn=True)
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for key, value in (start or {}).items():
            self.fmu.setReal([self.vr[key]], [value])
        self.fmu.exitInitializationMode()
        self.t = 0.0

    def get(self, names):
        return np.array(self.fmu.getReal([self.vr[n] for n in names]))

    def set(self, names, values):
        self.fmu.setReal([self.vr[n] for n in names], list(values))

    def step(self):
        self.fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=STEP)
        self.t += STEP

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def shared_libpython():
    """The shared Python library of this interpreter, or None (built without --enable-shared)."""
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        return None
    path = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY")
    return path if path.is_file() else None


def compile_c_host(source: Path, exe: Path) -> tuple[Path, Path]:
    """A C host program built with the machine's C compiler (skips the test without one or a shared libpython):
    (the program, libpython)."""
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        pytest.skip("no C compiler (gcc or cc) on this machine: the C host cannot be built")
    libpython = shared_libpython()
    if libpython is None:
        pytest.skip("this Python has no shared libpython (built without --enable-shared): a C host cannot load it")
    build = subprocess.run([cc, "-Wall", "-Wextra", "-Werror", "-o", str(exe), str(source), "-ldl", "-lm"],
                           capture_output=True, text=True)
    assert build.returncode == 0, build.stderr
    return exe, libpython


def extracted(fmu_path, into: Path) -> tuple[Path, str, object]:
    """The FMU unzipped into `into`: (its binary, its resources folder as a file: URI, its model description)."""
    with zipfile.ZipFile(fmu_path) as z:
        z.extractall(into)
    md = fmpy.read_model_description(str(fmu_path))
    binary = into / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    return binary, (into / "resources").as_uri(), md


def host_environment(preload=None) -> dict:
    """The environment a C host needs for the FMU: this venv's site-packages on PYTHONPATH (numpy, numba,
    pythonfmu, ...; the project: see fmu/build.py), and libpython as LD_PRELOAD if given."""
    import os
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "LD_PRELOAD")}
    env["PYTHONPATH"] = sysconfig.get_paths()["purelib"]
    if preload is not None:
        env["LD_PRELOAD"] = str(preload)
    return env
