"""Print the README's table of current results from validation/expected.py (what `sphfsi check` reads) and the
shipped case files: `python tools/results_table.py`, pasted into the README (a unit test checks it is there)."""
import sys
from pathlib import Path

from sphfsi.core.case import load_case
from sphfsi.validation.expected import MEASURED, results_table

CASES = Path(__file__).resolve().parents[1] / "cases"


def shipped() -> dict:
    return {name: load_case(CASES / f"{name}.toml")[1] for name in MEASURED}


if __name__ == "__main__":
    sys.stdout.write(results_table(shipped()))
