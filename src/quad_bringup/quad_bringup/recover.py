"""``recover``: make the run folder of a killed launcher whole again.

    recover RUN_FOLDER

A launcher stopped by ``kill -9`` (or a power cut) leaves ``summary.json`` saying
``running`` with a pid that is gone, a ``flight.csv`` that ends at its last flush (written
every simulated second) and a ``flight.mcap`` without its summary and footer, which MCAP
readers refuse. This reads the recording record by record with the mcap library's stream
reader up to the first incomplete record (the chunk being filled at the kill is lost),
writes the complete records into a new, readable ``flight.mcap`` (the original is kept as
``flight.mcap.truncated``), rebuilds ``flight.csv`` from it when that gives more steps,
and rewrites ``summary.json`` with ``exit_status: killed`` and what was recovered.
``./quad plot`` runs this itself on such a folder.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path


def launcher_gone(summary: dict) -> bool:
    """True when the summary is a launcher's "running" and that launcher no longer runs."""
    if summary.get("exit_status") != "running":
        return False
    pid = summary.get("launcher_pid")
    if not isinstance(pid, int):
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
    return b"fly" not in cmd


def mcap_readable(path: Path) -> bool:
    from mcap.reader import make_reader
    try:
        with open(path, "rb") as f:
            return make_reader(f).get_summary() is not None
    except Exception:          # noqa: BLE001 (any failure means: not readable as it is)
        return False


def recover_mcap(src: Path, dst: Path) -> dict:
    """Copy every complete record of ``src`` (possibly truncated) into a new MCAP ``dst``;
    returns counts and why reading stopped."""
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader
    from mcap.writer import CompressionType, Writer

    schemas, channels = {}, {}
    n_msgs, stopped = 0, "end of file"
    with open(src, "rb") as f, open(dst, "wb") as out:
        w = Writer(out, compression=CompressionType.ZSTD)
        w.start(profile="ros2", library="quad_sim recover")
        reader = StreamReader(f, record_size_limit=max(1 << 16, src.stat().st_size))
        try:
            for rec in reader.records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
                elif isinstance(rec, Channel):
                    if rec.schema_id and rec.schema_id not in schemas:
                        continue
                    channels[rec.id] = w.register_channel(
                        rec.topic, rec.message_encoding, schemas.get(rec.schema_id, 0),
                        dict(rec.metadata))
                elif isinstance(rec, Message) and rec.channel_id in channels:
                    w.add_message(channels[rec.channel_id], rec.log_time, rec.data,
                                  rec.publish_time, rec.sequence)
                    n_msgs += 1
        except Exception as e:       # noqa: BLE001 (a truncated tail ends the reading)
            stopped = f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"
        w.finish()
    return {"messages": n_msgs, "channels": len(channels), "stopped_at": stopped}


def recover(run: Path, say=print) -> dict:
    """Recover ``run`` in place (see the module doc); returns what was done."""
    import numpy as np

    from quad_bringup import bag
    from quad_bringup.metrics import summarize
    from quad_bringup.recorder import read_csv, write_csv

    summary_path = run / "summary.json"
    try:
        summary = json.loads(summary_path.read_text())
    except (OSError, ValueError):
        summary = {}
    done: dict = {}
    mcap = run / "flight.mcap"
    if mcap.exists() and not mcap_readable(mcap):
        truncated = run / "flight.mcap.truncated"
        os.replace(mcap, truncated)
        done["mcap"] = recover_mcap(truncated, mcap)
        say(f"recover: flight.mcap rebuilt from {done['mcap']['messages']} complete "
            f"messages (reading stopped at {done['mcap']['stopped_at']}); the original is "
            f"{truncated.name}")
    table = None
    csv = run / "flight.csv"
    try:
        table = read_csv(csv)
    except (OSError, ValueError):
        table = np.zeros((0, 31))
    if mcap.exists():
        try:
            from_mcap, _ = bag.read_table(mcap)
        except Exception as e:       # noqa: BLE001
            say(f"recover: flight.mcap gives no flight table ({e})")
            from_mcap = None
        if from_mcap is not None and len(from_mcap) > len(table):
            write_csv(csv, from_mcap)
            done["flight_csv"] = {"rows_before": int(len(table)), "rows": int(len(from_mcap)),
                                  "from": "flight.mcap"}
            say(f"recover: flight.csv rebuilt from flight.mcap: {len(table)} -> "
                f"{len(from_mcap)} steps")
            table = from_mcap
    if summary.get("exit_status") == "running" or done:
        out = dict(summary)
        if len(table):
            out.update(summarize(table))
        out["exit_status"] = "killed" if summary.get("exit_status") == "running" else \
            summary.get("exit_status")
        out["message"] = "the launcher ended without finishing the run folder; recovered"
        out["recovered"] = done
        out["record"] = {"rows": int(len(table)), "complete": False,
                         "problem": "the launcher was killed: the flight stops at the last "
                                    "step recorded"}
        tmp = summary_path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(out, indent=2, default=str) + "\n")
        os.replace(tmp, summary_path)
        say(f"recover: summary.json says killed; {len(table)} steps recorded")
    return done


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="recover", description=__doc__.splitlines()[0])
    ap.add_argument("run", help="run folder")
    a = ap.parse_args(argv)
    run = Path(a.run)
    if not run.is_dir():
        print(f"recover: {run} is not a run folder", file=sys.stderr)
        return 2
    try:
        summary = json.loads((run / "summary.json").read_text())
    except (OSError, ValueError):
        summary = {"exit_status": "running"}
    if summary.get("exit_status") == "running" and not launcher_gone(summary):
        print(f"recover: {run} is still being flown (launcher pid "
              f"{summary.get('launcher_pid')})", file=sys.stderr)
        return 2
    recover(run, say=lambda m: print(m, file=sys.stderr))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
