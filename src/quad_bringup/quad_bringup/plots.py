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
    _save(fig, files[-1])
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
        _save(fig, files[-1])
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


def load(src: Path, say=lambda m: None) -> np.ndarray:
    """The flight table of a run folder (its flight.csv, else its flight.mcap; a killed
    launcher's folder or a cut recording recovered first, quad_bringup.recover) or of an
    .mcap recording (one cut anywhere gives its complete steps; nothing is written beside
    it). FileNotFoundError / ValueError (recover.BadRun, bag.NotARecording) with the
    reason; OSError (disk) from the recovery."""
    from quad_bringup import bag
    from quad_bringup.recover import BadRun, examine, needs_recovery, recover

    src = Path(src)
    if src.suffix == ".mcap" and src.is_dir():
        raise BadRun(f"{src} is a folder, not an MCAP recording")
    if src.is_dir():
        folder = examine(src, allow_live=True)      # a flight under way: what it holds
        if needs_recovery(folder):
            recover(src, say=say)
            folder = examine(src)
        if folder.csv is not None:
            if folder.csv_cut:
                say(f"plot: the last line of {src / 'flight.csv'} is cut: left out")
            return folder.csv
        if folder.has_mcap:
            src = src / "flight.mcap"
        else:
            raise FileNotFoundError(f"{src} holds neither flight.csv nor flight.mcap")
    elif not src.exists():
        raise FileNotFoundError(f"{src} is neither a run folder nor an .mcap recording (it "
                                f"does not exist)")
    if src.suffix == ".mcap":
        table, ft = bag.read_table(src)
        if ft.cut:
            say(f"plot: {src} is cut ({ft.cut}): drawing its {len(table)} complete steps")
        return table
    raise FileNotFoundError(f"{src} is neither a run folder nor an .mcap recording")


def _save(fig, path: Path) -> None:
    """Save a figure whole or not at all (runfolder.replace_with)."""
    from quad_bringup.runfolder import replace_with
    replace_with(path, lambda tmp: fig.savefig(tmp, dpi=110))


def main(argv=None) -> int:
    from quad_bringup.runfolder import disk_problem

    ap = argparse.ArgumentParser(prog="plot", description=__doc__.splitlines()[0])
    ap.add_argument("run", help="run folder (flight.csv) or MCAP recording (flight.mcap)")
    ap.add_argument("--out", help="folder for the figures (default: the run folder, or the "
                    "recording's folder)")
    a = ap.parse_args(argv)
    src = Path(a.run)
    say = lambda m: print(m, file=sys.stderr)  # noqa: E731
    try:
        data = load(src, say)
        if len(data) < 2:
            print(f"plot: {src} has fewer than two control steps", file=sys.stderr)
            return 2
        out = Path(a.out) if a.out else (src if src.is_dir() else src.parent)
        out.mkdir(parents=True, exist_ok=True)
        name = src.name if src.is_dir() else f"{src.parent.name}/{src.name}"
        files = plot_flight(data, out, name)
    except (FileNotFoundError, ValueError) as e:
        print(f"plot: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"plot: {disk_problem(e) or e}", file=sys.stderr)
        return 1
    for f in files:
        print(f)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


def plot_estimation(est: dict, out_dir: Path, title: str = "") -> list:
    """fig8_estimation.png: the estimator's error (estimate - truth) in position (mm) and
    attitude (mrad) per axis with its +-3 sigma band (quad_bringup.bag.read_estimation)."""
    plt = _mpl()
    t, err, sig = est["t"], est["err"], est["sigma"]
    fig, axes = plt.subplots(2, 3, figsize=(11, 5.5), sharex=True)
    names = ("x", "y", "z", "roll", "pitch", "yaw")
    for i, ax in enumerate(axes.flat):
        scale, unit = (1e3, "mm") if i < 3 else (1e3, "mrad")
        ax.fill_between(t, -3.0 * sig[:, i] * scale, 3.0 * sig[:, i] * scale, color="0.85",
                        label="±3σ")
        ax.plot(t, err[:, i] * scale, "r-", lw=0.6, label="estimate − truth")
        ax.set_title(names[i])
        ax.set_ylabel(unit)
        if i >= 3:
            ax.set_xlabel("t [s]")
    axes[0, 0].legend(loc="upper right", fontsize=7)
    fig.suptitle(f"state estimate vs ground truth {title}")
    fig.tight_layout()
    path = Path(out_dir) / "fig8_estimation.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]
