"""Paper-style figures (Figures 4-7 of the study) from a flight table.

``plot RUN`` (``./quad plot RUN``) draws them from a run folder (its flight.csv) or from an
MCAP recording (``runs/<name>/flight.mcap``: the same table, rebuilt by quad_bringup.bag); the
PNGs go into the folder (``--out DIR`` elsewhere).
"""
from __future__ import annotations

import argparse
from pathlib import Path
import sys

import numpy as np

from quad_bringup.metrics import IDX


def _mpl():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_flight(data: np.ndarray, out_dir: Path, title: str = "") -> list:
    plt = _mpl()
    c = lambda n: data[:, IDX[n]]  # noqa: E731
    t = c("t")
    out_dir = Path(out_dir)
    files = []

    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(c("x_ref"), c("y_ref"), c("z_ref"), "b-", lw=1.2, label="reference")
    ax.plot(c("x"), c("y"), c("z"), "r--", lw=1.0, label="quadcopter")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend()
    ax.set_title(f"3-D path {title}")
    files.append(out_dir / "fig4_path3d.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)

    def grid(name, rows, ylabel_unit):
        fig, axs = plt.subplots(len(rows), 1, figsize=(9, 2.3 * len(rows)), sharex=True)
        for axi, (label, series) in zip(np.atleast_1d(axs), rows):
            for s, style, lab in series:
                axi.plot(t, s, style, lw=1.0, label=lab)
            axi.set_ylabel(f"{label} [{ylabel_unit}]")
            axi.grid(True, alpha=0.3)
            if len(series) > 1:
                axi.legend(loc="upper right", fontsize=8)
        np.atleast_1d(axs)[-1].set_xlabel("t [s]")
        fig.suptitle(f"{name} {title}")
        fig.tight_layout()
        files.append(out_dir / f"{name}.png")
        fig.savefig(files[-1], dpi=110)
        plt.close(fig)

    grid("fig5a_position", [(a, [(c(f"{a}_ref"), "b-", "reference"), (c(a), "r--", "actual")])
                            for a in "xyz"], "m")
    grid("fig5b_attitude", [(a, [(c(f"{a}_sp"), "b-", "setpoint"), (c(a), "r--", "actual")])
                            for a in ("roll", "pitch", "yaw")], "rad")
    grid("fig6a_velocity", [(f"v{a}", [(c(f"v{a}_ref"), "b-", "reference"),
                                       (c(f"v{a}"), "r--", "actual")]) for a in "xyz"], "m/s")
    grid("fig6b_inputs", [("U1 [N]" if i == 1 else f"U{i} [N m]", [(c(f"u{i}"), "k-", "")])
                          for i in range(1, 5)], "")
    grid("fig7a_position_error", [(f"e_{a}", [(c(f"{a}_ref") - c(a), "k-", "")]) for a in "xyz"],
         "m")
    grid("fig7b_attitude_error", [(f"e_{a}", [(c(f"{a}_sp") - c(a), "k-", "")])
                                  for a in ("roll", "pitch", "yaw")], "rad")
    return files


def _recover_if_killed(run: Path) -> None:
    """A run folder whose launcher was killed is recovered first (quad_bringup.recover)."""
    import json

    from quad_bringup.recover import launcher_gone, mcap_readable, recover
    try:
        summary = json.loads((run / "summary.json").read_text())
    except (OSError, ValueError):
        summary = {}
    mcap = run / "flight.mcap"
    if launcher_gone(summary) or (summary.get("exit_status") not in (None, "running")
                                  and mcap.exists() and not mcap_readable(mcap)):
        recover(run, say=lambda m: print(m, file=sys.stderr))


def load(src: Path) -> np.ndarray:
    """The flight table of a run folder (its flight.csv, else its flight.mcap) or of an .mcap
    recording; FileNotFoundError / ValueError with the reason."""
    src = Path(src)
    if src.is_dir():
        _recover_if_killed(src)
        if (src / "flight.csv").exists():
            from quad_bringup.recorder import read_csv
            return read_csv(src / "flight.csv")
        if (src / "flight.mcap").exists():
            src = src / "flight.mcap"
        else:
            raise FileNotFoundError(f"{src} holds neither flight.csv nor flight.mcap")
    if src.suffix == ".mcap" and src.is_file():
        from quad_bringup.bag import read_table
        return read_table(src)[0]
    raise FileNotFoundError(f"{src} is neither a run folder nor an .mcap recording")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="plot", description=__doc__.splitlines()[0])
    ap.add_argument("run", help="run folder (flight.csv) or MCAP recording (flight.mcap)")
    ap.add_argument("--out", help="folder for the figures (default: the run folder, or the "
                    "recording's folder)")
    a = ap.parse_args(argv)
    src = Path(a.run)
    try:
        data = load(src)
    except (FileNotFoundError, ValueError, OSError) as e:
        print(f"plot: {e}", file=sys.stderr)
        return 2
    if len(data) < 2:
        print(f"plot: {src} has fewer than two control steps", file=sys.stderr)
        return 2
    out = Path(a.out) if a.out else (src if src.is_dir() else src.parent)
    out.mkdir(parents=True, exist_ok=True)
    name = src.name if src.is_dir() else f"{src.parent.name}/{src.name}"
    for f in plot_flight(data, out, name):
        print(f)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
