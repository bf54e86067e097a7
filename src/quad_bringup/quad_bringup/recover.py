"""``recover``: make the run folder of a killed launcher whole again.

    recover RUN_FOLDER

A launcher stopped by ``kill -9`` (or a power cut) leaves ``summary.json`` saying
``running`` with a pid that is gone, a ``flight.csv`` that ends at its last flush (written
every simulated second, its last line possibly cut) and a ``flight.mcap`` without its
summary and footer, which MCAP readers refuse. This reads the recording record by record up
to the first incomplete one (the chunk being filled at the kill is lost; a recording cut
anywhere else, in its summary section or footer, loses nothing), writes the complete
records into a new, readable ``flight.mcap``, rebuilds ``flight.csv`` from it when that
gives more steps (else from its own complete rows when its last line is cut), and rewrites
``summary.json`` with ``exit_status: killed`` and what was recovered.

Recover never destroys its input: every new file is written in full into a staging folder
inside the run folder, checked, and only then renamed into place; a file it replaces is
kept beside it as ``NAME.truncated``. On a disk error the run folder is left as it was
(one line, exit 1); a folder that needs nothing is left alone, so a second recover is a
no-op. Files that are not what a run folder holds (summary.json not a JSON object, a
launcher_pid that is no process id, flight.mcap not an MCAP recording, flight.csv not a
flight table) are one line and exit 2. ``./quad plot`` runs this itself on such a folder.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

PID_MAX = 1 << 22            # the kernel's upper bound for pid_max
STAGING = ".recover."        # + pid: the staging folder inside the run folder


class BadRun(ValueError):
    """A run folder, or a file in it, that is not what a run folder holds."""


def read_summary(run: Path) -> dict | None:
    """The run's summary.json as a dict, None when there is none; BadRun when it is not a
    run summary. ``null`` stands where a number was NaN (runfolder.json_text)."""
    path = Path(run) / "summary.json"
    from quad_bringup.metrics import regular_file
    if not (path.exists() or path.is_symlink()):
        return None
    try:
        regular_file(path, "a run summary")
    except ValueError as e:
        raise BadRun(str(e)) from None
    try:
        data = json.loads(path.read_bytes())
    except UnicodeDecodeError:
        raise BadRun(f"{path} is not a run summary (not text)") from None
    except json.JSONDecodeError as e:
        raise BadRun(f"{path} is not valid JSON ({e.msg}: line {e.lineno}, column "
                     f"{e.colno})") from None
    except RecursionError:
        raise BadRun(f"{path} is not a run summary (nested too deep)") from None
    if not isinstance(data, dict):
        raise BadRun(f"{path} holds a JSON {type(data).__name__}, not a run summary (an "
                     f"object)")
    status = data.get("exit_status")
    if status is not None and not isinstance(status, str):
        raise BadRun(f"{path}: exit_status {status!r} is not a name")
    if "launcher_pid" in data:
        pid = data["launcher_pid"]
        if isinstance(pid, bool) or not isinstance(pid, int) or not 0 < pid <= PID_MAX:
            raise BadRun(f"{path}: launcher_pid {str(pid)[:40]!r} is not a process id")
    return data


def launcher_gone(summary: dict | None) -> bool:
    """True when the summary is a launcher's "running" (or there is none: the launcher was
    killed before writing it) and that launcher no longer runs. ``summary`` as
    :func:`read_summary` gives it."""
    if summary is None:
        return True
    if summary.get("exit_status") != "running":
        return False
    pid = summary.get("launcher_pid")
    if pid is None:
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        return False
    # A live process with that pid: the launcher, unless the pid was reused.
    try:
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return True
    return b"fly" not in cmd and b"quad_bringup.launcher" not in cmd


def mcap_readable(path: Path) -> bool:
    """True when the mcap library reads ``path`` as it is."""
    from quad_bringup import bag
    try:
        return bag.recording_state(path) is None
    except (ValueError, OSError):
        return False


@dataclass
class Folder:
    """What :func:`examine` found in a run folder."""
    run: Path
    summary: dict | None
    live: bool                   # its launcher still runs: the files are being written
    killed: bool                 # the launcher ended without finishing the folder
    mcap_cut: str | None         # why flight.mcap needs rebuilding; None: absent or readable
    has_mcap: bool
    csv: object                  # the complete rows of flight.csv (None: no flight.csv)
    csv_cut: str                 # the cut last line of flight.csv ("" when none)

    @property
    def unrecovered(self) -> bool:
        """A killed launcher's folder that no recover has finished yet."""
        return self.killed and not (self.summary and
                                    self.summary.get("exit_status") == "killed")

    def needs(self) -> list:
        """What recover would do, in words ([] when nothing)."""
        out = []
        if self.unrecovered:
            out.append("the launcher was killed")
        if self.mcap_cut:
            out.append(f"flight.mcap is cut ({self.mcap_cut})")
        if self.csv_cut:
            out.append("the last line of flight.csv is cut")
        return out


def examine(run, allow_live: bool = False) -> Folder:
    """Look at a run folder without changing it; BadRun (one line) for a folder or file that
    is not what a run folder holds, or one whose launcher still runs (unless
    ``allow_live``); OSError when the disk will not let it be read."""
    from quad_bringup import bag
    from quad_bringup.metrics import read_csv_cut

    run = Path(run)
    if not run.exists():
        raise BadRun(f"{run} does not exist")
    if not run.is_dir():
        raise BadRun(f"{run} is not a run folder")
    summary = read_summary(run)
    if summary is None and not any((run / n).exists() or (run / n).is_symlink()
                                   for n in ("flight.csv", "flight.mcap")):
        raise BadRun(f"{run} is not a run folder (no summary.json, flight.csv or "
                     f"flight.mcap)")
    live = summary is not None and summary.get("exit_status") == "running" and \
        not launcher_gone(summary)
    if live and not allow_live:
        raise BadRun(f"{run} is still being flown (launcher pid {summary['launcher_pid']})")
    killed = not live and (summary is None or summary.get("exit_status") in ("running",
                                                                              "killed"))
    mcap = run / "flight.mcap"
    mcap_cut, has_mcap = None, mcap.exists() or mcap.is_symlink()
    if has_mcap:
        try:
            mcap_cut = bag.recording_state(mcap)
        except bag.NotARecording as e:
            raise BadRun(str(e)) from None
    table, cut = None, ""
    csv = run / "flight.csv"
    if csv.exists() or csv.is_symlink():
        try:
            table, cut = read_csv_cut(csv)
        except ValueError as e:
            raise BadRun(str(e)) from None
    return Folder(run, summary, live, killed, mcap_cut, has_mcap, table, cut)


def needs_recovery(folder: Folder) -> bool:
    """True when plot should recover the folder before drawing it: a folder whose summary
    says its launcher was killed and that is not recovered yet, or a cut recording."""
    if folder.live:
        return False
    return (folder.summary is not None and folder.unrecovered) or folder.mcap_cut is not None


def recover_mcap(src: Path, dst: Path) -> dict:
    """Copy every complete record of ``src`` (an MCAP recording, possibly cut) into a new,
    complete MCAP ``dst``, fsync'd; returns counts and why reading stopped."""
    from mcap.records import Channel, Message, Schema
    from mcap.writer import CompressionType, Writer

    from quad_bringup import bag

    scan = bag.CutRecording(src)
    schemas, channels = {}, {}
    n_msgs = 0
    with open(dst, "wb") as out:
        w = Writer(out, compression=CompressionType.ZSTD)
        started = False
        for rec in scan.records():
            if not started:
                w.start(profile=scan.profile or bag.PROFILE,
                        library=scan.library or "quad_sim recover")
                started = True
            if isinstance(rec, Schema):
                schemas[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
            elif isinstance(rec, Channel):
                channels[rec.id] = w.register_channel(
                    rec.topic, rec.message_encoding, schemas.get(rec.schema_id, 0),
                    dict(rec.metadata))
            elif isinstance(rec, Message):
                w.add_message(channels[rec.channel_id], rec.log_time, rec.data,
                              rec.publish_time, rec.sequence)
                n_msgs += 1
        if not started:
            w.start(profile=scan.profile or bag.PROFILE,
                    library=scan.library or "quad_sim recover")
        stopped = scan.stopped or "end of file"
        if scan.stopped:
            w.add_metadata(bag.RECOVERED_METADATA, {"stopped_at": stopped})
        w.finish()
        out.flush()
        os.fsync(out.fileno())
    return {"messages": n_msgs, "channels": len(channels), "stopped_at": stopped}


def _kept_name(path: Path) -> Path:
    """``NAME.truncated``, or ``NAME.truncated-2``, ... when that is taken: a kept original
    is never overwritten."""
    for i in range(1, 1000):
        kept = path.with_name(path.name + (".truncated" if i == 1 else f".truncated-{i}"))
        if not (kept.exists() or kept.is_symlink()):
            return kept
    raise FileExistsError(f"no free name to keep {path} under")


def _put(staged: Path, target: Path) -> Path | None:
    """Rename ``staged`` over ``target``; an existing ``target`` is kept (hard link, else
    rename) as NAME.truncated first. Returns where the original is kept."""
    kept = None
    if target.exists() or target.is_symlink():
        kept = _kept_name(target)
        try:
            os.link(target, kept, follow_symlinks=False)
        except OSError:
            os.rename(target, kept)
    os.replace(staged, target)
    return kept


def _clear_stale_staging(run: Path) -> None:
    """Remove the staging folders of recovers that died (their pid is gone)."""
    for d in run.glob(STAGING + "*"):
        try:
            pid = int(d.name[len(STAGING):])
            os.kill(pid, 0)
            continue
        except ProcessLookupError:
            pass
        except (ValueError, PermissionError, OverflowError):
            continue
        shutil.rmtree(d, ignore_errors=True)


def recover(run, say=print) -> dict:
    """Recover ``run`` in place (see the module doc); returns what was done ({} when the
    folder needs nothing). BadRun for a folder that is not a run folder; OSError (disk)
    with the folder left as it was."""
    from quad_bringup.runfolder import write_json

    f = examine(run)
    run = f.run
    if not f.needs():
        say(f"recover: {run} needs nothing" + ("" if f.unrecovered or not f.killed else
                                               " (recovered before)"))
        return {}
    _clear_stale_staging(run)
    staging = run / f"{STAGING}{os.getpid()}"
    staging.mkdir()
    done: dict = {}
    try:
        source = _stage_mcap(f, staging, done)
        table = _stage_csv(f, _mcap_table(f, source, say), staging, done)
        out = _recovered_summary(f, table, done)
        write_json(staging / "summary.json", out)
        # Everything is written and read back: rename it into place, the summary last (a
        # recover stopped in between leaves a folder the next recover finishes).
        _put_in_place(f, staging, done, say)
        os.replace(staging / "summary.json", run / "summary.json")
        say(f"recover: summary.json says {out.get('exit_status')}; {len(table)} steps "
            f"recorded")
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return done


def _stage_mcap(f: Folder, staging: Path, done: dict) -> Path:
    """A cut flight.mcap's complete records into ``staging``, read back (``done["mcap"]``
    says what was copied); returns the recording to take the flight from."""
    from quad_bringup import bag

    mcap = f.run / "flight.mcap"
    if not f.mcap_cut:
        return mcap
    source = staging / "flight.mcap"
    done["mcap"] = recover_mcap(mcap, source)
    if bag.recording_state(source) is not None:
        raise BadRun(f"the flight.mcap rebuilt from {mcap} does not read back")
    return source


def _mcap_table(f: Folder, source: Path, say):
    """The flight table of the recording ``source``; None when there is no recording or it
    gives no table (said)."""
    from quad_bringup import bag

    if not f.has_mcap:
        return None
    try:
        table, _ = bag.read_table(source)
    except ValueError as e:
        say(f"recover: flight.mcap gives no flight table ({e})")
        return None
    return table


def _stage_csv(f: Folder, from_mcap, staging: Path, done: dict):
    """The flight table the run folder will hold: the recording's when it has more steps
    than flight.csv, else flight.csv's complete rows. A new flight.csv goes into ``staging``
    when that differs from the file (``done["flight_csv"]`` says how)."""
    from quad_bringup.metrics import COLUMNS, csv_text
    from quad_bringup.runfolder import write_text

    import numpy as np

    table = f.csv if f.csv is not None else np.zeros((0, len(COLUMNS)))
    new_csv = None
    if from_mcap is not None and len(from_mcap) > len(table):
        new_csv = from_mcap
        done["flight_csv"] = {"rows_before": int(len(table)), "rows": int(len(from_mcap)),
                              "from": "flight.mcap"}
    elif f.csv_cut:
        new_csv = table
        done["flight_csv"] = {"rows_before": int(len(table)), "rows": int(len(table)),
                              "from": "flight.csv", "dropped_cut_line": f.csv_cut[:200]}
    if new_csv is None:
        return table
    write_text(staging / "flight.csv", csv_text(new_csv))
    return new_csv


def _recovered_summary(f: Folder, table, done: dict) -> dict:
    """The run's summary after recovery: the old one, the figures of ``table``, what was
    done, and for a killed launcher's run ``exit_status: killed``."""
    from quad_bringup.metrics import summarize

    out = dict(f.summary or {})
    if len(table):
        out.update(summarize(table))
    out["recovered"] = done
    if f.killed:
        out["exit_status"] = "killed"
        out["message"] = "the launcher ended without finishing the run folder; recovered"
        out["record"] = {"rows": int(len(table)), "complete": False,
                         "problem": "the launcher was killed: the flight stops at the "
                                    "last step recorded"}
    return out


def _put_in_place(f: Folder, staging: Path, done: dict, say) -> None:
    """The staged flight.mcap and flight.csv renamed over the run folder's (each original
    kept beside it), said."""
    if f.mcap_cut:
        kept = _put(staging / "flight.mcap", f.run / "flight.mcap")
        m = done["mcap"]
        say(f"recover: flight.mcap rebuilt from {m['messages']} complete messages "
            f"(reading stopped at {m['stopped_at']}); the original is {kept.name}")
    if "flight_csv" in done:
        kept = _put(staging / "flight.csv", f.run / "flight.csv")
        c = done["flight_csv"]
        how = (f"its cut last line dropped ({len(f.csv_cut)} characters)"
               if c["from"] == "flight.csv" else "rebuilt from flight.mcap")
        say(f"recover: flight.csv: {how}: {c['rows_before']} -> {c['rows']} steps" +
            (f"; the original is {kept.name}" if kept else ""))


def main(argv=None) -> int:
    from quad_bringup.runfolder import disk_problem

    ap = argparse.ArgumentParser(prog="recover", description=__doc__.splitlines()[0])
    ap.add_argument("run", help="run folder")
    a = ap.parse_args(argv)
    run = Path(a.run)
    try:
        recover(run, say=lambda m: print(m, file=sys.stderr))
    except BadRun as e:
        print(f"recover: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        why = disk_problem(e) or f"{e.strerror or e} ({e.filename})"
        print(f"recover: {why}; {run} is left as it was", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
