"""sphfsi: fully Lagrangian ISPH-TLSPH fluid-structure co-simulation, run as cooperating services.

The installed namespace; each subpackage is a top-level folder of the checkout, in layers that import only
downwards (docs/architecture.md):

    sphfsi.core            shared SPH core: kernel, neighbours, corrections, geometry, case files, run output, and
                           the participant protocol (contract, wire format, service loop)
    sphfsi.solid_service   the TL-SPH solid participant          sphfsi.fluid_service   the ISPH fluid participant
    sphfsi.fmu             the solid as an FMI 2.0 co-simulation FMU
    sphfsi.coupler         coupling schemes, accelerations, and the transports that reach participants
    sphfsi.validation      comparisons with reference data, their plots and the data
    sphfsi.app             the command line and the case runner (`python -m sphfsi`), and the Python API:
                           sphfsi.load_case, sphfsi.run, sphfsi.open_run (sphfsi.app.api)
"""
import os
import pkgutil

# With a non-editable install, a Python started in the checkout finds this folder first (the current directory
# is on sys.path) and the subpackages, installed elsewhere, would be missing: look for them in every `sphfsi`
# folder on sys.path (the installed one included). An editable install maps them and needs nothing of this.
__path__ = pkgutil.extend_path(__path__, __name__)

# SuperLU and pyamg run serially; a multi-threaded BLAS under them only fights numba's worker threads for the
# cores (measured: an AMG setup of 0.2 s alone took up to 4 s after numba kernels had run). Must be set before
# numpy loads its BLAS, hence here, in the package every module of the project is imported through.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")


def _tbb_threading_layer() -> None:
    """numba's parallel loops on Intel TBB (work stealing) where the `tbb` wheel is installed and the user chose
    no layer: beside another busy process OpenMP's two threads took about twice the time of one thread, TBB's
    work stealing did not (benchmarks/results/threads_spin.md), with the same numbers to the last bit. The wheel puts libtbb.so.12 in <prefix>/lib, where numba's TBB pool does not look: it is loaded here,
    globally, before numba, so that the pool finds it already there and numba's default order (TBB first, then
    OpenMP) takes it; in every process of a run, as each imports this package (a launched service inherits
    the environment, not the loaded library)."""
    if os.environ.get("NUMBA_THREADING_LAYER", "default") not in ("default", "tbb"):
        return   # the user chose another layer
    import ctypes
    from importlib import metadata
    try:
        files = metadata.files("tbb") or []
    except metadata.PackageNotFoundError:
        return
    for f in files:
        if f.name == "libtbb.so.12":
            try:
                ctypes.CDLL(str(f.locate()), mode=ctypes.RTLD_GLOBAL)
            except OSError:
                pass     # not loadable here: numba goes on to OpenMP
            return


_tbb_threading_layer()


def _version() -> str:
    from importlib import metadata
    try:
        return metadata.version("sphfsi")
    except metadata.PackageNotFoundError:   # run from a checkout that was never installed
        return "0+unknown"


__version__ = _version()


# The Python API (sphfsi.app.api), loaded when first asked for: a service process imports this package too and
# needs none of it.
_API = {"load_case": "sphfsi.app.api", "run": "sphfsi.app.api", "open_run": "sphfsi.app.api",
        "LoadedCase": "sphfsi.app.api", "Run": "sphfsi.app.api", "CaseError": "sphfsi.core.case",
        "RunFailed": "sphfsi.app.runner", "ParticipantLost": "sphfsi.app.runner",
        "OutputFailed": "sphfsi.app.runner"}
__all__ = sorted(_API)


def __getattr__(name):
    if name in _API:
        import importlib
        return getattr(importlib.import_module(_API[name]), name)
    raise AttributeError(f"module 'sphfsi' has no attribute {name!r}")
