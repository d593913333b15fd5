"""Where the benchmarks keep their results: benchmarks/results/NAME.jsonl (one record appended per run) and,
for those that have one, NAME.md (the latest run's summary, quoted by the README)."""
import json
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def record_result(name: str, record: dict, summary: str | None = None) -> Path:
    """Append `record` to NAME.jsonl, rewrite NAME.md with `summary` if given; returns the .jsonl path."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{name}.jsonl"
    with open(path, "a") as f:
        f.write(json.dumps(record) + "\n")
    if summary is not None:
        (RESULTS / f"{name}.md").write_text(summary)
    return path
