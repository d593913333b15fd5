"""An output file that cannot be written: one error naming the file and the cause, whatever raised it.

A full disk, a quota, a file removed or made read-only under a running run, an I/O error: each reaches the
writers as an OSError (from Python's own files, or from h5py with the C library's errno inside its message).
OutputError says which file and why in one line; the run ends with its own exit status (app/cli.py), keeping
what was written before, and `sphfsi resume` continues once the cause is gone.
"""
import errno
import functools
import re
from pathlib import Path

_CAUSES = {
    errno.ENOSPC: "no space left on the device",
    errno.EDQUOT: "the disk quota is exceeded",
    errno.EFBIG: "the file is larger than this process may write (a file size limit)",
    errno.EROFS: "the file system is read-only",
    errno.EACCES: "permission denied",
    errno.EPERM: "permission denied",
    errno.EIO: "an input/output error (the device)",
    errno.ENOENT: "it (or its folder) was removed under the run",
}
_H5_ERRNO = re.compile(r"errno = (\d+)")


class OutputError(Exception):
    """`path` could not be written: `cause` in words (the errno's, where one is known)."""

    def __init__(self, path, cause: str):
        super().__init__(f"cannot write {path}: {cause}")
        self.path = Path(path)
        self.cause = cause


def cause_of(e: OSError) -> str:
    """The cause of a failed write in words: from its errno, or the errno an h5py message carries."""
    code = e.errno
    if code is None:
        found = _H5_ERRNO.search(str(e))
        code = int(found.group(1)) if found else None
    if code in _CAUSES:
        return _CAUSES[code]
    return e.strerror or str(e) or type(e).__name__


def _os_error_in(e: BaseException) -> OSError | None:
    """The OSError at the root of `e`: itself, or one it was raised from or during. h5py's file-object driver
    calls the file's methods again while the first failure is still pending (closing after a failed write), and
    Python reports that as a SystemError raised from the OSError."""
    seen = set()
    while e is not None and id(e) not in seen:
        if isinstance(e, OSError):
            return e
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return None


def writes(path_of):
    """Decorator of an output method: an OSError inside it (or a SystemError h5py raised from one) becomes
    OutputError naming the file `path_of(self)` (the file the method writes) and its cause; an OutputError passes
    unchanged."""
    def decorate(method):
        @functools.wraps(method)
        def wrapper(self, *args, **kwargs):
            try:
                return method(self, *args, **kwargs)
            except (OSError, SystemError) as e:
                root = _os_error_in(e)
                if root is None:
                    raise
                raise OutputError(path_of(self), cause_of(root)) from None
        return wrapper
    return decorate
