"""The solid as an FMI 2.0 co-simulation FMU driven through fmpy: a solid-side participant
(sphfsi.core.protocol.contract.SolidSide) whose calls are FMI calls.

    from sphfsi.coupler.fmu_participant import FmuParticipant
    p = FmuParticipant("runs/gate/solid.fmu")    # e.g. built by sphfsi.fmu.build.build_case_fmu from the case
    p.initialise()                                 # fmi2Instantiate, SetupExperiment, Enter/ExitInitializationMode
    p.set_interface_loads(f); p.advance(0.001)    # fmi2SetReal fx[i], fy[i]; fmi2DoStep
    p.interface_kinematics()                       # fmi2GetReal x[i], y[i], vx[i], vy[i]
    p.save(); p.restore()                          # fmi2GetFMUstate / fmi2SetFMUstate (implicit coupling)
    p.set_state(p.get_state())                     # fmi2SerializeFMUstate / fmi2DeSerializeFMUstate (checkpoints)
    p.close()                                      # fmi2Terminate, fmi2FreeInstance, extracted files removed

It knows the FMU only by its model description: inputs fx[i], fy[i]; outputs x[i], y[i], vx[i], vy[i] and the
probe columns; locals solid_time, solid_steps, kinetic_energy, strain_energy (fmu/solid_slave.py). Frames hold
what the FMU outputs: the set `solid_interface` (position, velocity of the interface particles), none for a
solid-only case; the solid's other fields (stress, displacement of every particle, ...) are not in an FMU run's
frames. A refused step (the solid went unstable, a non-finite load) is raised as ParticipantFailure with the
FMU's logged error message; other failed FMI calls as FmuError with the call and the log.

Communication points are exact: each doStep's size is chosen so that current point + step size is the target
time to the last bit (what the in-process solid is advanced to), so that the FMU-driven run repeats the in-process
one's floating-point operations.
"""
import ctypes
import math
import shutil
import weakref
from pathlib import Path

import numpy as np

from sphfsi.core.protocol.contract import CallOutOfOrder, ParticipantFailure, points, state_of

_STATUS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]
STATE_FORMAT = "sphfsi-solid-fmu-state-2"   # get_state(): the FMU's serialised state and this side's counters
_LOCALS = ("solid_time", "solid_steps", "kinetic_energy", "strain_energy")


class FmuError(RuntimeError):
    """An FMI call to the solid FMU failed (other than a refused step); the message has the FMU's log."""


def exact_step(t0: float, t1: float) -> float:
    """A step size h with t0 + h == t1 exactly in floating point (t1 - t0 is not always one)."""
    h = t1 - t0
    for _ in range(16):
        s = t0 + h
        if s == t1:
            return h
        h = math.nextafter(h, math.inf if s < t1 else -math.inf)
    return t1 - t0


class _LogRouter:
    """The one logger of every FMU instance this process proxies through fmpy.

    An FMU's logger is variadic, which ctypes cannot receive; fmpy.logging.addLoggerProxy puts a native function in
    the callbacks that formats the message and passes it on to ONE process-wide Python target: that of the
    callbacks it was given last (fmpy's default callbacks, proxied when fmpy.fmi2 is imported, use the same one).
    A logger per participant would make every FMU of the process log to the newest participant, and once that
    one is gone, the next message of any FMU would call freed memory (a segmentation fault of the host). So the
    target is this one object, alive as long as the process: each participant's callbacks carry an id as their
    componentEnvironment, and a message goes to the participant of that id while it lives, anything else to
    fmpy's default printer."""
    _router = None

    @classmethod
    def get(cls) -> "_LogRouter":
        if cls._router is None:
            cls._router = cls()
        return cls._router

    def __init__(self):
        from fmpy.fmi1 import printLogMessage
        from fmpy.fmi2 import fmi2CallbackLoggerTYPE
        self._default = printLogMessage
        self._routes: dict[int, weakref.ref] = {}
        self._next = 0
        self._c_logger = fmi2CallbackLoggerTYPE(self._route)

    def connect(self, callbacks, participant) -> int:
        """Make `callbacks` log through this router to `participant._logger`; returns the route's id."""
        from fmpy.logging import addLoggerProxy
        self._next += 1
        self._routes[self._next] = weakref.ref(participant)
        callbacks.componentEnvironment = self._next
        callbacks.logger = self._c_logger
        addLoggerProxy(ctypes.byref(callbacks))
        return self._next

    def disconnect(self, route: int) -> None:
        self._routes.pop(route, None)

    def _route(self, environment, instance, status, category, message):
        ref = self._routes.get(environment)
        participant = ref() if ref is not None else None
        if participant is None:
            self._default(environment, instance, status, category, message)
        else:
            participant._logger(environment, instance, status, category, message)


class FmuParticipant:
    kind = "solid"

    def __init__(self, fmu_path, instance_name: str = "solid", log_all: bool = False):
        import fmpy
        self.path = Path(fmu_path)
        self.instance_name = instance_name
        self.log_all = log_all
        self.md = fmpy.read_model_description(str(self.path))
        cs = self.md.coSimulation
        if cs is None:
            raise FmuError(f"{self.path}: not a co-simulation FMU")
        self.can_save = bool(cs.canGetAndSetFMUstate)
        self.can_serialize = self.can_save and bool(cs.canSerializeFMUstate)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        missing = [n for n in _LOCALS if n not in self.vr]
        if missing:
            raise FmuError(f"{self.path}: not a solid FMU of this project (no variables {', '.join(missing)})")
        n = sum(1 for v in self.md.modelVariables if v.causality == "input" and v.name.startswith("fx["))
        self.n = n
        interface = {f"{c}[{i}]" for i in range(n) for c in ("x", "y", "vx", "vy")}
        self.columns = [v.name for v in self.md.modelVariables if v.causality == "output" and v.name not in interface]
        # value references as ctypes arrays (with an output buffer each), built once, not per call
        self._load_vr = self._refs([f"{c}[{i}]" for c in ("fx", "fy") for i in range(n)])
        self._kin_vr = self._refs([f"{c}[{i}]" for c in ("x", "y", "vx", "vy") for i in range(n)])
        self._probe_vr = self._refs(self.columns)
        self._energy_vr = self._refs(["kinetic_energy", "strain_energy"])
        self._time_vr = self._refs(["solid_time"])
        self._steps_vr = (ctypes.c_uint * 1)(self.vr["solid_steps"])
        self.log = []          # (status, message) of every message the FMU logged
        self.fmu = None
        self.unzip_dir = None
        self.t = 0.0
        self.steps = 0
        self._saved = None
        self._route = None     # of this instance's log messages (_LogRouter)

    # ---- low-level -------------------------------------------------------------------------------------
    def _logger(self, component, instance, status, category, message):
        text = message.decode("utf-8", "replace") if message else ""
        self.log.append((int(status), text))
        if self.log_all:
            print(f"[{_STATUS[status] if 0 <= status < len(_STATUS) else status}] {text}")

    def _errors_since(self, mark: int) -> str:
        msgs = [" ".join(m.split()) for s, m in self.log[mark:] if s >= 2]  # one line each
        return "; ".join(msgs) if msgs else "no message in the FMU's log"

    def _call(self, what: str, f, *args):
        from fmpy.fmi1 import FMICallException
        mark = len(self.log)
        try:
            return f(*args)
        except FMICallException as e:
            raise FmuError(f"solid FMU {self.path.name}: {what}: {e} {self._errors_since(mark)}") from None

    def _get_real(self, refs) -> np.ndarray:
        vr, out = refs
        self._call("fmi2GetReal", self.fmu.fmi2GetReal, self.fmu.component, vr, len(vr), out)
        return np.ctypeslib.as_array(out).copy()

    def _refs(self, names) -> tuple:
        vr = (ctypes.c_uint * len(names))(*[self.vr[n] for n in names])
        return vr, (ctypes.c_double * len(names))()

    # ---- participant operations ------------------------------------------------------------------------
    def initialise(self) -> dict:
        import fmpy
        from fmpy.fmi2 import (FMU2Slave, calloc, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, free)
        self.unzip_dir = fmpy.extract(str(self.path))
        cb = fmi2CallbackFunctions()
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._route = _LogRouter.get().connect(cb, self)
        self._callbacks = cb  # referenced for the life of the instance
        fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzip_dir,
                        modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=self.instance_name)
        mark = len(self.log)
        try:
            fmu.instantiate(callbacks=cb, loggingOn=True)
        except Exception:
            raise FmuError(f"solid FMU {self.path.name}: fmi2Instantiate failed: {self._errors_since(mark)}") from None
        self.fmu = fmu
        self._call("fmi2SetupExperiment", fmu.setupExperiment, None, 0.0)
        self._call("fmi2EnterInitializationMode", fmu.enterInitializationMode)
        self._call("fmi2ExitInitializationMode", fmu.exitInitializationMode)
        self.t = 0.0
        self.steps = self._read_steps()
        return {"kind": self.kind, "transport": "fmu", "fmu": str(self.path), "interface_particles": self.n,
                "probes": list(self.columns), "can_get_and_set_state": self.can_save}

    def _read_steps(self) -> int:
        out = (ctypes.c_int * 1)()
        self._call("fmi2GetInteger", self.fmu.fmi2GetInteger, self.fmu.component, self._steps_vr, 1, out)
        return int(out[0])

    def interface_size(self) -> int:
        return self.n

    def interface_kinematics(self):
        values = self._get_real(self._kin_vr).reshape(4, self.n)
        return np.column_stack([values[0], values[1]]), np.column_stack([values[2], values[3]])

    def set_interface_loads(self, forces) -> None:
        forces = points(forces, "interface loads", self.n)
        vr, _ = self._load_vr
        values = np.ascontiguousarray(forces.T).ravel()  # fx[0..n-1], then fy[0..n-1]
        self._call("fmi2SetReal", self.fmu.fmi2SetReal, self.fmu.component, vr, len(vr),
                   values.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))

    def advance(self, t: float) -> dict:
        from fmpy.fmi1 import FMICallException
        if t <= self.t:
            return {"solid_steps": 0}
        mark = len(self.log)
        try:
            self.fmu.fmi2DoStep(self.fmu.component, self.t, exact_step(self.t, t), 1)
        except FMICallException as e:
            if e.status != 2:  # discard is a refused step; error/fatal are not expected from this FMU
                raise FmuError(f"solid FMU {self.path.name}: fmi2DoStep to t = {t!r}: {e} "
                               f"{self._errors_since(mark)}") from None
            failed_at = float(self._get_real(self._time_vr)[0])
            raise ParticipantFailure(self._errors_since(mark), failed_at) from None
        self.t = t
        before, self.steps = self.steps, self._read_steps()
        return {"solid_steps": self.steps - before}

    def save(self) -> None:
        if not self.can_save:
            raise FmuError(f"solid FMU {self.path.name}: canGetAndSetFMUstate is false, the implicit scheme "
                           "cannot restore it")
        if self._saved is not None:
            self._call("fmi2FreeFMUstate", self.fmu.freeFMUstate, self._saved[0])
        state = self._call("fmi2GetFMUstate", self.fmu.getFMUstate)
        self._saved = (state, self.t, self.steps)

    def restore(self) -> None:
        if self._saved is None:
            raise CallOutOfOrder("restore() without a save() before it")
        state, self.t, self.steps = self._saved
        self._call("fmi2SetFMUstate", self.fmu.setFMUstate, state)

    def get_state(self) -> dict:
        """The FMU's whole state serialised (fmi2GetFMUstate, fmi2SerializeFMUstate), for a checkpoint."""
        if not self.can_serialize:
            raise FmuError(f"solid FMU {self.path.name}: canSerializeFMUstate is false, its state cannot be kept in "
                           "a checkpoint")
        state = self._call("fmi2GetFMUstate", self.fmu.getFMUstate)
        try:
            data = self._call("fmi2SerializeFMUstate", self.fmu.serializeFMUstate, state)
        finally:
            self._call("fmi2FreeFMUstate", self.fmu.freeFMUstate, state)
        return {"format": STATE_FORMAT, "fmu_state": bytes(data), "t": self.t, "steps": self.steps}

    def set_state(self, state: dict) -> float:
        """Take a state from get_state() (fmi2DeSerializeFMUstate, fmi2SetFMUstate); one the FMU refuses (of
        another FMU, other parameters) is a ValueError with the FMU's message."""
        state_of(state, STATE_FORMAT, "the solid FMU")
        if not (isinstance(state.get("fmu_state"), bytes) and isinstance(state.get("t"), float)
                and isinstance(state.get("steps"), int)):
            raise ValueError(f"set_state: a state of the solid FMU without its fmu_state, t and steps "
                             f"({', '.join(sorted(state))})")
        if not self.can_serialize:
            raise FmuError(f"solid FMU {self.path.name}: canSerializeFMUstate is false, it cannot take a state")
        mark = len(self.log)
        fmu_state = self._call("fmi2DeSerializeFMUstate", self.fmu.deSerializeFMUstate, state["fmu_state"])
        try:
            self._call("fmi2SetFMUstate", self.fmu.setFMUstate, fmu_state)
        finally:
            self._call("fmi2FreeFMUstate", self.fmu.freeFMUstate, fmu_state)
        if any(status >= 2 for status, _ in self.log[mark:]):
            raise ValueError(f"set_state: the solid FMU {self.path.name} refused the state: {self._errors_since(mark)}")
        self.t, self.steps = state["t"], state["steps"]
        return self.t

    def probe_columns(self) -> list[str]:
        return list(self.columns)

    def probe_values(self) -> np.ndarray:
        return self._get_real(self._probe_vr) if self.columns else np.zeros(0)

    def output_fields(self):
        if not self.n:
            return {}
        x, v = self.interface_kinematics()
        return {"solid_interface": {"position": x, "velocity": v}}

    def diagnostics(self) -> dict:
        ke, se = self._get_real(self._energy_vr)
        return {"solid_steps": self._read_steps(), "kinetic_energy": float(ke), "strain_energy": float(se)}

    # ---- clean-up --------------------------------------------------------------------------------------
    def close(self) -> None:
        """Terminate and free the instance (errors ignored: this also runs after a failure) and remove the
        extracted FMU."""
        fmu, self.fmu = self.fmu, None
        if fmu is not None:
            try:
                if self._saved is not None:
                    fmu.freeFMUstate(self._saved[0])
            except Exception:
                pass
            self._saved = None
            try:
                fmu.terminate()
            except Exception:
                pass
            try:
                fmu.freeInstance()
            except Exception:
                pass
        if self.unzip_dir is not None:
            shutil.rmtree(self.unzip_dir, ignore_errors=True)
            self.unzip_dir = None
        if self._route is not None:
            _LogRouter.get().disconnect(self._route)
            self._route = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
