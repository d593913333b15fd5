"""steps_<kind>.csv: one line per participant step or coupling window, written as the run goes."""
import os
from pathlib import Path

from .errors import writes


class StepLog:
    """steps_<kind>.csv: one line per participant step (the fluid's PPE iterations and residual, dt, ...),
    written as the run goes. Columns come from the first record. `resume`: a position() of an earlier log of the
    same run (a checkpoint's): the file is cut back to it and appended to."""

    def __init__(self, path: Path, resume: int | None = None):
        self.path = path
        self.columns = None
        self.file = None
        if resume:
            from .rewind import cut
            cut(path, resume)
            with open(path, encoding="utf-8") as fh:
                self.columns = fh.readline().rstrip("\n").split(",")
            self.file = open(path, "a", buffering=1)
        elif resume == 0:   # the log had no line yet
            path.unlink(missing_ok=True)

    @writes(lambda self: self.path)
    def position(self) -> int:
        """Bytes written so far (0: no line yet)."""
        if self.file is None:
            return 0
        self.file.flush()
        return os.fstat(self.file.fileno()).st_size

    @writes(lambda self: self.path)
    def write(self, records: list[dict]) -> None:
        for r in records:
            if self.file is None:
                self.columns = list(r)
                self.file = open(self.path, "w", buffering=1)
                self.file.write(",".join(self.columns) + "\n")
            self.file.write(",".join(_cell(r.get(c, "")) for c in self.columns) + "\n")

    @writes(lambda self: self.path)
    def close(self):
        if self.file is not None:
            self.file.close()


def _cell(value) -> str:
    """Numbers as repr (floats round-trip exactly), words as they are."""
    return value if isinstance(value, str) else repr(value)
