"""Putting a run directory back to where a checkpoint saw it, so that a resumed run appends to its files as the
uninterrupted run would have: result.h5 cut to its first frames (result.xdmf is rewritten by the writer with the same frames), probes.csv and
the step logs to their sizes then.

The checkpoint was written after those frames and rows, so the files hold at least that much; anything past it
(rows and frames of the time after the checkpoint, a last frame of a failed state) is dropped. result.h5 is cut
through the undo journal (journal.py), so a kill while cutting leaves it as it was.
"""
import os
import re
from pathlib import Path

import h5py

from .journal import JournaledFile, recover
from .layout import JOURNAL, PROBES_CSV, RESULT_H5, RESULT_XDMF, XDMF_GROUP


class RewindError(ValueError):
    """The run directory's files do not reach the checkpoint's positions (they were changed or removed since)."""


_FRAME = re.compile(r'^      <Grid Name="frame_(\d{6})"', re.MULTILINE)
_END = "    </Grid>\n  </Domain>\n</Xdmf>\n"


def cut(path: Path, size: int) -> None:
    """Cut a file written by appending (probes.csv, steps_<kind>.csv) to its first `size` bytes; size 0: the file
    did not exist yet, and goes."""
    path = Path(path)
    if size == 0:
        path.unlink(missing_ok=True)
        return
    have = path.stat().st_size if path.is_file() else None
    if have is None or have < size:
        raise RewindError(f"{path.name} holds {have or 0} bytes, the checkpoint saw {size}")
    os.truncate(path, size)


def unreachable(out_dir, position: dict) -> str | None:
    """What of a run directory no longer reaches a checkpoint's output position (output files missing or
    shorter than the checkpoint saw), read without changing anything; None if all of it does."""
    out = Path(out_dir)
    if not (out / RESULT_H5).is_file():
        return f"{RESULT_H5} is missing"
    sizes = {PROBES_CSV: int(position.get("probes_bytes", 0)),
             **{f"steps_{kind}.csv": int(n) for kind, n in (position.get("steps") or {}).items()}}
    for name, size in sizes.items():
        have = (out / name).stat().st_size if (out / name).is_file() else None
        if size and (have is None or have < size):
            return f"{name} is missing" if have is None else f"{name} holds {have} bytes, the checkpoint saw {size}"
    xdmf_path = out / RESULT_XDMF
    frames = int(position.get("frames", 0))
    listed = len(xdmf_frames(xdmf_path.read_text(encoding="utf-8"))) if xdmf_path.is_file() else 0
    if listed < frames:
        return f"{RESULT_XDMF} lists {listed} frames, the checkpoint saw {frames}"
    return None


def xdmf_frames(text: str) -> list[str]:
    """The frame elements of a result.xdmf (xdmf.document's text), in order."""
    starts = [m.start() for m in _FRAME.finditer(text)]
    end = text.rfind(_END)
    if end < 0 or (starts and end < starts[-1]):
        return []
    return [text[a:b] for a, b in zip(starts, starts[1:] + [end])]


def rewind_frames(out_dir, frames: int) -> tuple[list[str], dict[int, str]]:
    """Keep the first `frames` frames of result.h5; returns the XDMF elements of those frames, from result.xdmf
    (the writer rewrites it with them and goes on), and the kept frames' connectivity datasets by particle count
    (which the writer's later frames link to, as they would have)."""
    out = Path(out_dir)
    h5_path = out / RESULT_H5
    recover(out)   # a frame half-written when the run was killed
    if not h5_path.is_file():
        raise RewindError(f"{RESULT_H5} is missing")
    xdmf_path = out / RESULT_XDMF
    kept = xdmf_frames(xdmf_path.read_text(encoding="utf-8")) if xdmf_path.is_file() else []
    if len(kept) < frames:
        raise RewindError(f"{RESULT_XDMF} lists {len(kept)} frames, the checkpoint saw {frames}")
    kept = kept[:frames]
    journal = JournaledFile(h5_path, out / JOURNAL)
    try:
        with h5py.File(journal, "r+") as f:
            have = f["time"].shape[0]
            if have < frames:
                raise RewindError(f"{RESULT_H5} holds {have} frames, the checkpoint saw {frames}")
            for name in [n for n in f["frames"] if int(n) >= frames]:
                del f["frames"][name]
            f["time"].resize((frames,))
            connectivity = {}
            for name in sorted(f["frames"]):
                for group in f["frames"][name].values():
                    ds = group.get(f"{XDMF_GROUP}/connectivity")
                    if isinstance(ds, h5py.Dataset):
                        connectivity.setdefault(ds.shape[0], ds.name)
    except BaseException:
        journal.rollback()
        raise
    journal.commit()
    return kept, connectivity
