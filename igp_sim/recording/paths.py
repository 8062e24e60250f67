"""What kind of file a path is, in words, and the refusal of outputs that are not regular files.

The offline tools replace or write only regular files: a symlink at an output path would make
them overwrite its target, a FIFO would block them, a device or folder is never meant.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

__all__ = ['kind', 'open_regular_for_writing']


def kind(mode: int) -> str:
    """What a non-regular file is, in words (from its ``lstat`` mode)."""
    for test, name in ((stat.S_ISLNK, 'a symlink'), (stat.S_ISDIR, 'a folder'),
                       (stat.S_ISFIFO, 'a FIFO'), (stat.S_ISCHR, 'a character device'),
                       (stat.S_ISBLK, 'a block device'), (stat.S_ISSOCK, 'a socket')):
        if test(mode):
            return name
    return 'not a regular file'


def open_regular_for_writing(path: str | Path, what: str = 'output') -> int:
    """A descriptor of ``path`` opened for writing, truncated (created if missing), or
    ``ValueError`` if it exists and is not a regular file: a symlink is never followed
    (``O_NOFOLLOW``), a FIFO never opened (which could block), so the check cannot be raced.
    """
    path = Path(path)
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        mode = None
    if mode is not None and not stat.S_ISREG(mode):
        raise ValueError(f'{what} {path} is {kind(mode)}; refusing to write to it (only a '
                         'regular file is written or replaced)')
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK, 0o644)
    except OSError as exc:
        if exc.errno in (getattr(os, 'ELOOP', -1), getattr(os, 'ENXIO', -1)):
            raise ValueError(f'{what} {path} is not a regular file; refusing to write to it') \
                from None
        raise
    info = os.fstat(fd)
    if not stat.S_ISREG(info.st_mode):
        os.close(fd)
        raise ValueError(f'{what} {path} is {kind(info.st_mode)}; refusing to write to it')
    os.set_blocking(fd, True)
    os.ftruncate(fd, 0)
    return fd
