"""Long flight: the default configuration over the DDS graph for 30 simulated minutes (or
``--duration``), then each process's resident memory after 10 s of flight and at the end.

    python test/bench/soak.py [--duration 1800]      (inside ./quad's environment)

Prints a markdown table and writes runs/soak-*/ (the launcher's run folder: flight.csv,
summary.json with rss_mb, logs/).
"""
from __future__ import annotations

import argparse
import datetime as dt
import json
import subprocess
import sys
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="soak", description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=1800.0, help="s of simulated flight")
    ap.add_argument("--runs-dir", default="runs")
    a = ap.parse_args(argv)
    name = dt.datetime.now().strftime("soak-%Y%m%d-%H%M%S")
    cmd = [sys.executable, "-m", "quad_bringup.launcher", "--duration", str(a.duration),
           "--no-plots", "--runs-dir", a.runs_dir, "--name", name]
    rc = subprocess.call(cmd)
    s = json.loads((Path(a.runs_dir) / name / "summary.json").read_text())
    minutes = (s["sim_time_s"] - 10.0) / 60.0
    lines = [f"Soak: {s['sim_time_s']:.0f} s simulated in {s['wall_time_s']:.0f} s wall "
             f"(real-time factor {s['real_time_factor']:.2f}), outcome {s['exit_status']}, "
             f"max error after 5 s x/y/z {s['max_abs_err_x']:.2e} / {s['max_abs_err_y']:.2e} / "
             f"{s['max_abs_err_z']:.2e} m", "",
             "| process | RSS after 10 s (MiB) | RSS at the end (MiB) | growth per sim minute |",
             "|---|---|---|---|"]
    for proc, r in s["rss_mb"].items():
        lines.append(f"| {proc} | {r['start']:.1f} | {r['end']:.1f} | "
                     f"{(r['end'] - r['start']) / minutes:+.3f} MiB |")
    print("\n".join(lines))
    return rc


if __name__ == "__main__":
    raise SystemExit(main())
