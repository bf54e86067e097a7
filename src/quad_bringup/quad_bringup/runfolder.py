"""Run folders: one home for how ``fly``, ``tune``, ``compare`` and ``recover`` name, create
and write them.

- A run name is a name, never a path: :func:`check_name` refuses ``/``, ``..``, NUL, a
  leading ``-`` or ``.``, and control characters, before anything is created.
- A run folder is new and private to its run: :func:`make_run_dir` creates it with one
  ``mkdir`` (atomic), so two runs started in the same instant never share one.
- Files that are read as a whole (summaries, tables) are written atomically by
  :func:`write_text` / :func:`write_json`: a temp file in the same folder, fsync'd, then
  renamed over the old one. A reader sees the old file or the new one, never half of one.
- :func:`disk_problem` tells the errors a disk can give (full, read-only, no permission,
  the folder deleted) from the others, and says each in one line.
"""
from __future__ import annotations

import datetime as dt
import errno
import json
import math
import os
from pathlib import Path

# errno values that mean "the disk will not take this" rather than a bug.
DISK_ERRNOS = {
    errno.ENOSPC: "the disk is full",
    errno.EDQUOT: "the disk quota is exceeded",
    errno.EROFS: "the file system is read-only",
    errno.EACCES: "permission denied",
    errno.EPERM: "operation not permitted",
    errno.ENOENT: "the folder was deleted",
    errno.ESTALE: "the folder was deleted",
    errno.EIO: "an I/O error",
    errno.ENOTDIR: "a path component is not a folder",
    errno.EISDIR: "a folder stands where a file belongs",
}


class RunNameError(ValueError):
    """A run or campaign name that is not a plain name."""


def check_name(name: str, what: str = "--name") -> str:
    """``name`` if it is a plain folder name; ValueError saying why otherwise."""
    if not isinstance(name, str) or not name:
        raise RunNameError(f"{what}: a run name must not be empty")
    bad = None
    if "\x00" in name:
        bad = "holds a NUL byte"
    elif "/" in name or "\\" in name:
        bad = "holds a path separator; it is a name, not a path"
    elif name in (".", "..") or name.startswith("."):
        bad = "starts with '.'"
    elif name.startswith("-"):
        bad = "starts with '-'"
    elif any(ord(c) < 32 or ord(c) == 127 for c in name):
        bad = "holds a control character"
    elif len(name.encode("utf-8", "surrogateescape")) > 200:
        bad = "is longer than 200 bytes"
    if bad:
        raise RunNameError(f"{what} {name!r} {bad}")
    return name


def make_run_dir(root: str | os.PathLike, name: str | None, label: str) -> Path:
    """A new, empty run folder under ``root``. Without ``name``: time stamp (to the
    microsecond) + label, with -2, -3, ... added should another run have taken it in the
    same instant (mkdir is atomic: two runs never share one). A given ``name`` is checked
    by :func:`check_name` (ValueError) and refused if it exists (FileExistsError)."""
    root = Path(root)
    if name is not None:
        check_name(name)
    check_name(label, "label")
    root.mkdir(parents=True, exist_ok=True)
    if name:
        run_dir = root / name
        run_dir.mkdir()                 # FileExistsError: refused by the caller
        return run_dir
    base = dt.datetime.now().strftime("%Y%m%d-%H%M%S-%f-") + label
    for i in range(1, 1000):
        run_dir = root / (base if i == 1 else f"{base}-{i}")
        try:
            run_dir.mkdir()
            return run_dir
        except FileExistsError:
            continue
    raise FileExistsError(f"no free run folder name under {root}")


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` atomically (temp file in the same folder, fsync, rename).
    On an OSError the old file is left as it was and the temp file is removed."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise


def _finite(o):
    """JSON has no NaN or infinity: they are written as null."""
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, dict):
        return {k: _finite(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_finite(v) for v in o]
    return o


def json_text(data) -> str:
    """``data`` as strict JSON (NaN and infinities as null), indented, one trailing
    newline."""
    return json.dumps(_finite(data), indent=2, default=str, allow_nan=False) + "\n"


def write_json(path: str | os.PathLike, data) -> None:
    """:func:`write_text` of :func:`json_text`."""
    write_text(path, json_text(data))


def disk_problem(e: BaseException) -> str | None:
    """One line for an error the disk gave (full, read-only, no permission, deleted), or
    None when ``e`` is something else."""
    if isinstance(e, OSError) and e.errno in DISK_ERRNOS:
        where = f" ({e.filename})" if getattr(e, "filename", None) else ""
        return f"{DISK_ERRNOS[e.errno]}{where}"
    return None
