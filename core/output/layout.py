"""The files of a run directory (what each holds: the package docstring)."""

RESULT_H5 = "result.h5"
RESULT_XDMF = "result.xdmf"
PROBES_CSV = "probes.csv"
ENERGY_CSV = "steps_energy.csv"   # the energy account (core/energy.py), one row per probe instant
RUN_JSON = "run.json"
JOURNAL = ".result.h5.journal"

FORMAT_VERSION = 1

STATUSES = ("completed", "failed", "interrupted")  # the final values of run.json's status

# Subgroup of every particle-set group holding data that only the XDMF needs.
# Readers of the results skip it, so fields round-trip exactly as written.
XDMF_GROUP = "_xdmf"
