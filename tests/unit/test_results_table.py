"""The README's table of current results is the one generated from what `sphfsi check` reads
(validation/expected.py) and the shipped case files: the two cannot disagree."""
from sphfsi.core.case import load_case
from sphfsi.validation.expected import MEASURED, results_table
from support.paths import CASES, ROOT


def test_the_readme_shows_the_generated_results_table():
    cases = {name: load_case(CASES / f"{name}.toml")[1] for name in MEASURED}
    assert results_table(cases) in (ROOT / "README.md").read_text(), "run python tools/results_table.py"


def test_every_shipped_case_with_a_validation_has_a_row():
    shipped = {p.stem for p in CASES.glob("*.toml")}
    validated = {name for name in shipped if "validation" in load_case(CASES / f"{name}.toml")[1]}
    assert validated <= set(MEASURED), sorted(validated - set(MEASURED))
