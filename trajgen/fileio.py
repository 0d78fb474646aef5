"""Atomic file writes: a temporary file in the target folder, fsync, then ``os.replace``.

An interrupted run never leaves a half-written program or report under its real name. Files
are created with mode 0666 less the user's umask (as ``open`` would), not mkstemp's 0600, so
that another user (an upload service) can read the programs when the umask allows it.
"""

from __future__ import annotations

import hashlib
import os
import secrets
from pathlib import Path


def atomic_write_text(file: Path, text: str) -> None:
    """Write ``text`` to ``file`` through a temporary file and ``os.replace``."""
    atomic_write_bytes(file, text.encode("utf-8"))


def atomic_write_bytes(file: Path, data: bytes) -> None:
    """Write ``data`` to ``file`` through a temporary file and ``os.replace``."""
    file = Path(file)
    file.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = _create_temp(file)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, file)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def _create_temp(file: Path) -> tuple[int, Path]:
    """A new hidden ``.<name>.<random>.tmp`` beside ``file``, mode 0666 & ~umask."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
    while True:
        tmp = file.parent / f".{file.name}.{secrets.token_hex(6)}.tmp"
        try:
            return os.open(tmp, flags, 0o666), tmp
        except FileExistsError:
            continue


def sha256_file(file: str | Path) -> str:
    """Hex SHA-256 of a file's content (for provenance headers and resumable batches)."""
    h = hashlib.sha256()
    with open(file, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()
