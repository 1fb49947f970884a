"""Files in and out: decoding input, checking output paths up front, atomic writes.

Every file qdesign writes goes through :func:`write_text` / :func:`write_bytes` (a temporary
file in the same directory, renamed into place), so that a killed run leaves either the old
file or the new one, never half of one. ``tempfile.mkstemp`` creates files with mode 0600;
the permissions are set to what ``open()`` would give (``0666 & ~umask``) before the rename.
"""

from __future__ import annotations

import json
import os
import shutil
import stat
import tempfile
from pathlib import Path

from .errors import ProblemError

__all__ = ["read_text", "publish", "write_text", "write_bytes", "write_json", "check_output_file",
           "check_output_dir", "umask_mode"]


def umask_mode() -> int:
    """The mode ``open()`` gives a new file under the current umask (``0o666 & ~umask``)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


# no problem, measurement or design file is near this; a larger one (or /dev/zero) is refused
MAX_INPUT_BYTES = 64 * 2**20


def read_text(path, what: str = "file") -> str:
    """The UTF-8 text of ``path``, with every way of failing turned into a one-line error.

    Only regular files are read (a FIFO would block, a device never end), at most
    :data:`MAX_INPUT_BYTES` of them.

    Raises
    ------
    ProblemError
        If the file is missing, a directory, not a regular file, larger than
        :data:`MAX_INPUT_BYTES`, unreadable, or not UTF-8 text.
    """
    path = Path(path)
    try:
        st = os.stat(path)
        if stat.S_ISDIR(st.st_mode):
            raise IsADirectoryError
        if not stat.S_ISREG(st.st_mode):
            raise ProblemError(f"{what} {path} is not a regular file (a device, FIFO or "
                               "socket is not read)")
        if st.st_size > MAX_INPUT_BYTES:
            raise ProblemError(f"{what} {path} is {st.st_size / 2**20:.0f} MiB, more than the "
                               f"{MAX_INPUT_BYTES // 2**20} MiB an input may be")
        with open(path, "rb") as fh:
            data = fh.read(MAX_INPUT_BYTES + 1)  # a file that grows, or lies about its size
        if len(data) > MAX_INPUT_BYTES:
            raise ProblemError(f"{what} {path} holds more than the {MAX_INPUT_BYTES // 2**20} "
                               "MiB an input may be")
    except FileNotFoundError:
        raise ProblemError(f"{what} {path} does not exist") from None
    except IsADirectoryError:
        raise ProblemError(f"{what} {path} is a directory") from None
    except PermissionError:
        raise ProblemError(f"{what} {path} cannot be read (permission denied)") from None
    except OSError as exc:
        raise ProblemError(f"{what} {path} cannot be read ({exc.strerror})") from None
    if b"\x00" in data:
        raise ProblemError(f"{what} {path} is not a text file (it holds NUL bytes)")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ProblemError(f"{what} {path} is not UTF-8 text (byte {exc.start}: "
                           f"{exc.reason})") from None


def _writable_dir(directory: Path, what: str) -> None:
    """Raise unless ``directory`` exists as a writable directory or could be created."""
    d = Path(directory).resolve()
    probe = d
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise ProblemError(f"{what}: {probe} is not a directory")
    # os.access says yes to root everywhere (even /proc): try to create a file instead
    try:
        fd, tmp = tempfile.mkstemp(dir=probe, prefix=".qdesign-probe.")
    except OSError:
        raise ProblemError(f"{what}: {probe} is not writable") from None
    os.close(fd)
    os.unlink(tmp)


def check_output_file(path, what: str = "--json") -> None:
    """Fail before any work if ``path`` cannot be written as a file.

    Raises
    ------
    ProblemError
        If ``path`` is a directory, lies below a file, or its directory is not writable.
    """
    path = Path(path)
    if path.is_dir():
        raise ProblemError(f"{what}: {path} is a directory")
    if path.exists() and not os.access(path, os.W_OK):
        raise ProblemError(f"{what}: {path} is not writable")
    _writable_dir(path.parent if str(path.parent) else Path("."), what)


def check_output_dir(path, what: str = "--out") -> None:
    """Fail before any work if ``path`` cannot be used as an output directory."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ProblemError(f"{what}: {path} exists and is not a directory")
    _writable_dir(path, what)


def write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically, with the permissions the umask gives."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:  # e.g. the disk filled or permissions changed since the check
        raise ProblemError(f"cannot write {path}: {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, umask_mode())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def write_text(path, text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically (see :func:`write_bytes`)."""
    return write_bytes(path, text.encode("utf-8"))


def write_json(path, payload, *, indent: int | None = 2) -> Path:
    """Write ``payload`` as JSON (no NaN: ``allow_nan=False``) atomically."""
    return write_text(path, json.dumps(payload, indent=indent, allow_nan=False) + "\n")


def publish(out_dir, write_all, *, last: str, no_clobber: bool = False) -> list:
    """Write a command's set of outputs into ``out_dir`` as one set.

    ``write_all(tmp)`` writes every file into a fresh directory beside them and returns their
    paths; only when it has finished are they moved into ``out_dir`` (each move atomic), the
    old ``last`` file (the set's record, e.g. ``compare.json``) removed first and the new one
    moved last. An interrupted run therefore leaves the old set, or files without their
    record, never a record beside figures of another run; nothing half-written.

    With ``no_clobber`` no existing file is replaced: each file is linked into place, which
    fails if the name exists (atomic: two runs racing for one name cannot both get it); on
    a clash the files this call placed are removed again and :class:`ProblemError` names it.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".qdesign-", dir=out))
    try:
        paths = [Path(p) for p in write_all(tmp)]
        rec = out / last
        if rec.exists() and not no_clobber:
            rec.unlink()
        done = []
        for p in sorted(paths, key=lambda q: q.name == last):
            target = out / p.name
            if not no_clobber:
                os.replace(p, target)
            else:
                try:
                    os.link(p, target)
                except FileExistsError:
                    for q in done:
                        q.unlink(missing_ok=True)
                    raise ProblemError(f"{target} exists (written while this run worked, or "
                                       "before it): nothing written; remove it or pass "
                                       "--force") from None
            done.append(target)
        return done
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
