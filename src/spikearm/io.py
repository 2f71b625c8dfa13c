"""Results are written whole or not at all: write to a temporary file beside the target, then rename."""

import json
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path


def _umask() -> int:
    """The process's file-creation mask (read, then put back)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def check_writable(path):
    """`path`, if a file can be written there: not a folder, in a folder that exists (none is made);
    else a one-line ValueError naming what is wrong."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"output path {str(path)!r} is a folder; give a file name")
    if path.parent.exists() and not path.parent.is_dir():
        raise ValueError(f"cannot write {str(path)!r}: {str(path.parent)!r} is a file, not a folder; "
                         "choose a folder one can write to")
    if not path.parent.is_dir():
        raise ValueError(f"cannot write {str(path)!r}: folder {str(path.parent)!r} does not exist; "
                         "create it first or choose another")
    return path


@contextmanager
def atomic_path(path):
    """Yield a temporary path in `path`'s folder (which must exist: `check_writable`); on success it
    replaces `path` atomically."""
    path = check_writable(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix, dir=path.parent)
    except OSError as err:
        raise ValueError(f"cannot write {str(path)!r}: {err.strerror} ({err.filename}); "
                         "choose a folder one can write to") from None
    os.fchmod(fd, 0o666 & ~_umask())  # as a plain open() would create it (mkstemp makes it private)
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_json(path, data) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2) + "\n")
