"""One writer per output folder: an exclusive, advisory lock on the folder itself.

Two ``rovernav train`` (or ``reproduce``) processes writing one folder would interleave
their checkpoints, metrics and summaries. The lock is ``flock`` on a descriptor of the
folder (no lock file, so a refused command leaves the folder as it was); the system drops
it when the process ends, however it ends, so a killed run leaves no stale lock. Where
``fcntl`` is missing (Windows) or the file system has no ``flock`` the lock is a no-op.
"""

from __future__ import annotations

import os
from pathlib import Path

from rovernav.errors import UserError

try:
    import fcntl
except ImportError:  # pragma: no cover - not on POSIX
    fcntl = None


class FolderLock:
    """``acquire(folder)`` takes the folder's lock (``UserError`` where another process
    holds it); ``release()`` or leaving the ``with`` block gives it back."""

    def __init__(self, what: str = "writing into it"):
        self.what = what
        self._fd: int | None = None

    def acquire(self, folder: Path) -> None:
        if fcntl is None or self._fd is not None:
            return
        try:
            fd = os.open(folder, os.O_RDONLY)
        except OSError:
            return  # a folder that cannot be opened so: the writes will say what is wrong
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise UserError(
                f"{folder} is in use: another rovernav process is {self.what} (wait for it "
                "to end, or choose another --out)"
            ) from None
        except OSError:  # a file system without flock (some network mounts): no lock
            os.close(fd)
            return
        self._fd = fd

    @property
    def held(self) -> bool:
        return self._fd is not None

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the descriptor drops its lock
            self._fd = None

    def __enter__(self) -> FolderLock:
        return self

    def __exit__(self, *exc) -> None:
        self.release()
