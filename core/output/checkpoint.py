"""Checkpoint files: one run's state at one instant, written so that a kill at any moment leaves the previous
checkpoints intact, and read so that a truncated or corrupt one is told apart from a good one.

A run keeps its checkpoints in DIR/checkpoints/, one file per checkpoint named by its sequence number
(`000007.ckpt`); after each new one only the newest KEEP remain. What a checkpoint holds is the runner's business
(sphfsi.app.checkpoints); this module only writes and reads the files.

File format, version 1 (integers little-endian):

    offset  size  content
    0       8     magic b"SPHFSICK"
    8       4     format version (uint32, 1)
    12      8     payload length in bytes (uint64)
    20      32    SHA-256 of the payload
    52      ...   payload: one msgpack map (string keys)

Payload values are msgpack's nil, bool, int (64-bit), float (64-bit), str, bin, array and map; numpy arrays are
msgpack extension type 1 holding the msgpack array [dtype, shape, raw] (dtype the numpy type string with byte
order, e.g. "<f8"; bool, integer, float and complex only; shape a list of ints; raw the C-ordered bytes), as on
the participants' wire (docs/protocol.md). Nothing is pickled. numpy scalars are written as the Python numbers
they hold, tuples as arrays.

Writing: the whole file goes to a temporary name in the same folder, is flushed and fsync'ed, renamed into place,
and the folder is fsync'ed, so a checkpoint is either complete under its name or absent. Reading checks magic,
version, length and checksum before decoding anything.
"""
import hashlib
import os
import re
import secrets
import struct
from pathlib import Path

from sphfsi.core.protocol import wire

FOLDER = "checkpoints"       # under the run directory
KEEP = 2                     # checkpoints kept: the newest and the one before it
MAGIC = b"SPHFSICK"
VERSION = 1
_HEADER = struct.Struct("<8sIQ32s")
_NAME = re.compile(r"^(\d{6,})\.ckpt$")


class CheckpointError(ValueError):
    """A checkpoint file that cannot be used; the message says why (truncated, corrupt, another format)."""


def encode(content: dict) -> bytes:
    """The whole file for `content` (header and payload)."""
    try:   # the participants' own wire encoding: arrays as extension type 1, nothing pickled
        payload = wire.encode(content)
    except wire.WireError as e:
        raise TypeError(f"a checkpoint cannot hold this content: {e}") from None
    return _HEADER.pack(MAGIC, VERSION, len(payload), hashlib.sha256(payload).digest()) + payload


def decode(data: bytes) -> dict:
    """The content of a whole file; CheckpointError when it is not a complete, intact checkpoint."""
    if len(data) < _HEADER.size:
        raise CheckpointError(f"truncated: {len(data)} bytes, shorter than the header")
    magic, version, length, digest = _HEADER.unpack_from(data)
    if magic != MAGIC:
        raise CheckpointError("not a checkpoint file (wrong magic)")
    if version != VERSION:
        raise CheckpointError(f"checkpoint format version {version}, this program reads version {VERSION}")
    payload = memoryview(data)[_HEADER.size:]
    if len(payload) != length:
        raise CheckpointError(f"truncated: {len(payload)} of {length} payload bytes" if len(payload) < length
                              else f"{len(payload) - length} bytes beyond its end")
    if hashlib.sha256(payload).digest() != digest:
        raise CheckpointError("corrupt: checksum mismatch")
    try:
        content = wire.decode(payload)
    except wire.WireError as e:   # cannot happen for a file this module wrote: the checksum matched
        raise CheckpointError(f"undecodable payload ({e})") from None
    if not isinstance(content, dict):
        raise CheckpointError(f"payload is a {type(content).__name__}, not a map")
    return content


def folder(out_dir) -> Path:
    return Path(out_dir) / FOLDER


def listed(out_dir) -> list[tuple[int, Path]]:
    """(sequence number, path) of the checkpoint files of a run directory, oldest first."""
    d = folder(out_dir)
    if not d.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in d.iterdir() if (m := _NAME.match(p.name))]
    return sorted(found)


def write(out_dir, sequence: int, content: dict) -> tuple[Path, int]:
    """Write checkpoint number `sequence` atomically (module docstring), then remove all but the newest KEEP.
    Returns (path, size in bytes)."""
    d = folder(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    data = encode(content)
    path = d / f"{sequence:06d}.ckpt"
    tmp = d / f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
        os.fsync(fd)
    except BaseException:
        os.close(fd)
        tmp.unlink(missing_ok=True)
        raise
    os.close(fd)
    os.replace(tmp, path)
    _fsync_dir(d)
    for _, old in listed(out_dir)[:-KEEP]:
        old.unlink(missing_ok=True)
    for stale in d.glob(".*.tmp"):   # of a writer killed mid-write
        stale.unlink(missing_ok=True)
    return path, len(data)


def _fsync_dir(d: Path) -> None:
    try:
        fd = os.open(d, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def read(path) -> dict:
    try:
        data = Path(path).read_bytes()
    except OSError as e:
        raise CheckpointError(f"cannot be read: {e.strerror or e}") from None
    return decode(data)


def latest(out_dir, usable=lambda content: None) -> tuple[dict | None, Path | None, list[tuple[Path, str]]]:
    """The newest good checkpoint of a run directory: (content, path, skipped), skipped the newer files that could
    not be used, each with the reason, newest first. `usable(content)` may add a reason of its own (a string) to
    skip one. (None, None, skipped) when no checkpoint is usable."""
    skipped = []
    for _, path in reversed(listed(out_dir)):
        try:
            content = read(path)
        except CheckpointError as e:
            skipped.append((path, str(e)))
            continue
        reason = usable(content)
        if reason:
            skipped.append((path, reason))
            continue
        return content, path, skipped
    return None, None, skipped
