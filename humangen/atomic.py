"""Write-then-rename, so a crash never leaves a half-written file in place of a good one."""
from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path


_UMASK = os.umask(0)
os.umask(_UMASK)
TMP_SUFFIX = ".tmp"


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike):
    """Yield a temporary path beside `path`; on success fsync it, rename it over `path` and fsync the folder;
    on error remove it.

    The temporary file is named `.NAME.XXXXXXXX.tmp`: hidden, and ending in `.tmp` whatever the target's suffix,
    so a file left by a killed writer (SIGKILL skips the clean-up) never matches a data pattern like `**/*.bvh`.
    Writers that pick a format from the file name must therefore be told the format (savefig(format=...),
    to_csv(compression=...), np.savez on an open file).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=TMP_SUFFIX)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes files owner-only; give them the usual mode
        _fsync_file(tmp)  # the data must be on disk before the rename makes it the file
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    _fsync_dir(path.parent)  # and the rename itself must survive a power cut


def _fsync_file(p) -> None:
    fd = os.open(p, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:  # platforms that cannot open a folder (Windows) have no folder fsync either
        return
    try:
        with contextlib.suppress(OSError):  # some file systems refuse fsync on a folder; the rename still stands
            os.fsync(fd)
    finally:
        os.close(fd)


def write_text(path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)
