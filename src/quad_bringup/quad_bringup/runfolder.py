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
import shutil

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


def replace_with(path: str | os.PathLike, write) -> None:
    """``write(tmp)`` makes the new file at a temp path beside ``path``, which it then
    replaces whole (a figure, a rebuilt recording): a reader never sees half a file, and
    on any error the old file stays and the temp file is removed."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp{path.suffix}")
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise


def disk_problem(e: BaseException) -> str | None:
    """One line for an error the disk gave (full, read-only, no permission, deleted), or
    None when ``e`` is something else."""
    if isinstance(e, OSError) and e.errno in DISK_ERRNOS:
        where = f" ({e.filename})" if getattr(e, "filename", None) else ""
        return f"{DISK_ERRNOS[e.errno]}{where}"
    return None


# -- a flight's run folder while it is written ------------------------------------------

# The outcomes of a flight the disk ended: full (or over quota), or any other refusal
# (read-only, no permission, the folder deleted).
DISK_FULL, DISK_ERROR = "disk_full", "disk_error"
FULL_ERRNOS = (errno.ENOSPC, errno.EDQUOT)
RESERVE_BYTES = 256 * 1024   # kept free in the run folder for the final summary.json
RESERVE_NAME = ".fly-reserve"


class WholeWrites:
    """A file written unbuffered, each ``write`` whole or not at all: a write the disk
    refuses part-way (or that Ctrl-C interrupts between two system calls) is cut back to
    where it started, so the file always ends after a complete unit (a csv chunk of rows,
    an MCAP record). ``cut`` is True if even the cut-back failed."""

    def __init__(self, path):
        self.path = path
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self.size = 0
        self.cut = False

    def write(self, data) -> int:
        view = memoryview(data).cast("B")
        start = self.size
        try:
            while len(view):
                n = os.write(self.fd, view)
                view = view[n:]
                self.size += n
        except BaseException as e:
            try:
                os.ftruncate(self.fd, start)
                os.lseek(self.fd, start, os.SEEK_SET)     # the next write follows it
                self.size = start
            except OSError:
                self.cut = self.size != start
            if isinstance(e, OSError):
                e.filename = e.filename or str(self.path)
            raise
        return len(data)

    def tell(self) -> int:
        return self.size

    def flush(self) -> None:
        """Nothing is buffered here: each write is the system's already."""

    def close(self) -> None:
        if self.fd >= 0:
            fd, self.fd = self.fd, -1
            try:
                os.close(fd)
            except OSError:
                pass

    def linked(self) -> bool:
        """False once the file has been deleted (its folder removed) while open."""
        try:
            return self.fd < 0 or os.fstat(self.fd).st_nlink > 0
        except OSError:
            return False


class RowFile(WholeWrites):
    """flight.csv as it grows: rows as ``np.savetxt(fmt="%.9g")`` writes them, each chunk
    one whole write. After a refusal ``error`` keeps it and later rows are not written, so
    the file never ends in half a row."""

    def __init__(self, path: Path):
        from quad_bringup.metrics import COLUMNS
        super().__init__(path)
        self.rows = 0
        self.first_t = self.last_t = None
        self.error: OSError | None = None
        self.write((",".join(COLUMNS) + "\n").encode())

    def append(self, rows) -> bool:
        """Append ``rows`` (a 2-D array); False (and ``error``) when the disk refused."""
        if self.error is not None:
            return False
        fmt = ",".join(["%.9g"] * rows.shape[1]) + "\n"
        try:
            self.write("".join(fmt % tuple(r) for r in rows).encode())
        except OSError as e:
            self.error = e
            return False
        self.rows += len(rows)
        self.first_t = rows[0, 0] if self.first_t is None else self.first_t
        self.last_t = rows[-1, 0]
        return True


class RunFolder:
    """The run folder of one flight and the disk errors its writers met: which one came
    first, the outcome it makes, what the folder still holds, and the final summary.json
    written in the room kept for it (RESERVE_BYTES, freed on a disk error)."""

    def __init__(self, path: Path, csv: RowFile):
        self.path = path
        self.summary_path = path / "summary.json"
        self.csv = csv
        self.reserve = path / RESERVE_NAME
        st = os.stat(path)
        self.ident = (st.st_dev, st.st_ino)
        self._error: OSError | None = None
        self.gone = False             # the folder was deleted (or replaced) under the flight
        self.summary_problem = ""

    @classmethod
    def create(cls, root, name: str | None, label: str, running: dict) -> "RunFolder":
        """A new run folder (:func:`make_run_dir`) with flight.csv's header, the reserve
        and ``running`` as its first summary.json (exit_status ``running`` and the
        launcher's pid: a launcher killed before its final summary leaves it, which
        ./quad recover and ./quad plot read as ``killed``). FileExistsError, ValueError (a
        name that is not one) or OSError otherwise, with nothing left behind."""
        path = make_run_dir(root, name, label)
        csv = None
        try:
            csv = RowFile(path / "flight.csv")
            run = cls(path, csv)
            _reserve(run.reserve, RESERVE_BYTES)
            write_json(run.summary_path, {**running, "exit_status": "running",
                                          "launcher_pid": os.getpid()})
            return run
        except BaseException:
            if csv is not None:
                csv.close()
            shutil.rmtree(path, ignore_errors=True)      # ours, made just now: nothing flew
            raise

    def remove(self) -> None:
        """Remove the run folder of a flight that could not start."""
        self.csv.close()
        shutil.rmtree(self.path, ignore_errors=True)

    def fail(self, e: OSError) -> None:
        if self._error is None:
            self._error = e

    def error(self, recording=None) -> OSError | None:
        """The first disk error of the run folder's writers: flight.csv's, or the
        ``recording``'s (quad_bringup.recording.Recording: flight.mcap's) (None: none so
        far)."""
        if self._error is None:
            for e in (self.csv.error, recording.error if recording is not None else None):
                if e is not None:
                    self._error = e
                    break
        return self._error

    def check_still_there(self) -> None:
        """Note a run folder deleted or replaced under the flight (its files, still open,
        would take every write and keep none)."""
        if self.gone:
            return
        try:
            st = os.stat(self.path)
            same = (st.st_dev, st.st_ino) == self.ident
        except OSError:
            same = False
        if not same or not self.csv.linked():
            self.gone = True
            self._error = FileNotFoundError(errno.ENOENT, "the run folder was deleted",
                                            str(self.path))

    def outcome(self, recording=None) -> tuple:
        """(exit status, message) of the first disk error."""
        e = self.error(recording)
        if self.gone:
            return DISK_ERROR, f"the run folder was deleted ({self.path})"
        status = DISK_FULL if e.errno in FULL_ERRNOS else DISK_ERROR
        return status, disk_problem(e) or f"{e.strerror or e} ({e.filename})"

    def kept(self, recording: dict) -> str:
        """What the run folder holds after a disk error, in one line."""
        if self.gone:
            return "nothing (the run folder was deleted)"
        c = self.csv
        if c.rows:
            csv = (f"flight.csv holds {c.rows} complete rows, "
                   f"t = {c.first_t:.2f}..{c.last_t:.2f} s")
        else:
            csv = "flight.csv holds no row"
        if c.cut:
            csv += " and a cut row at its end"
        out = [csv]
        if recording:
            if recording.get("mcap_finished", True):
                out.append(f"flight.mcap finished ({recording['mcap_messages']} messages)")
            elif recording.get("mcap_chunks_kept"):
                out.append(f"flight.mcap holds {recording['mcap_chunks_kept']} complete "
                           f"chunks up to log time {recording['mcap_kept_until_s']:.2f} s, "
                           f"unfinished (./quad recover {self.path} makes it readable)")
            else:
                out.append("flight.mcap holds no complete chunk")
        return "; ".join(out)

    def write_summary(self, summary: dict) -> bool:
        """The final summary.json. When the disk refuses it, the reserve is given back, the
        summary takes the disk's outcome and it is tried once more; ``summary_problem``
        (also on the console) says why it could not be written."""
        if self.error() is not None:
            self.release()
        for attempt in (1, 2):
            if self.gone:
                self.summary_problem = "summary.json not written: the run folder was deleted"
                break
            try:
                write_json(self.summary_path, summary)
                self.summary_problem = ""
                return True
            except OSError as e:
                why = disk_problem(e)
                if why is None:
                    raise
                self.fail(e)
                self.check_still_there()
                self.release()
                self.summary_problem = f"summary.json not written: {why}"
                if summary.get("exit_status") not in (DISK_FULL, DISK_ERROR):
                    status, message = self.outcome()
                    summary.update(exit_status=status, message=message)
                    summary["record"].update(complete=False, problem=message)
        return False

    def release(self) -> None:
        """Give the reserved room back to the disk."""
        try:
            self.reserve.unlink()
        except OSError:
            pass


def _reserve(path: Path, size: int) -> None:
    """A file of ``size`` bytes really allocated (a file system without fallocate gets
    zeros written)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        try:
            os.posix_fallocate(fd, 0, size)
        except OSError as e:
            if e.errno not in (errno.EOPNOTSUPP, errno.EINVAL):
                raise
            os.write(fd, b"\0" * size)
    finally:
        os.close(fd)
