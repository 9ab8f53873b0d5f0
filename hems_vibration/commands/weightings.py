"""``hems-vibration weightings``: the ISO 2631 / 8041 weightings as a table and a figure."""

from __future__ import annotations

import argparse

import numpy as np

from hems_vibration.bands import band_centres
from hems_vibration.tables import Column, Table, print_blocks
from hems_vibration.weighting import (DEFAULT_MAX_ERROR, WEIGHTINGS, digital_error, frequency_response,
                                      min_sample_rate)

HELP = "print the weighting factors at one-third-octave centres and the digital errors; --png draws the magnitudes"

NB_REV_BAND_HZ = (15.0, 30.0)  # where Nb/rev of HEMS rotors falls (25 Hz for 5 blades at 300 rpm)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--png", metavar="FILE", help="draw all weighting magnitudes (log-log), 15-30 Hz shaded")
    parser.add_argument("--sample-rate", type=float, action="append", metavar="HZ",
                        help="sample rate(s) for the digital-error table (default 1000, 2000, 4000); repeatable")


def factor_table() -> Table:
    """|W| at the one-third-octave band centres 0.1-400 Hz (exact centres), one column per weighting."""
    f = band_centres(-10, 26)
    names = list(WEIGHTINGS)
    return Table("|W(f)| of the ISO 2631 / ISO 8041-1 weightings at one-third-octave band centres",
                 (Column("f (Hz)", "left"), *(Column(n) for n in names)),
                 tuple((f"{fi:.4g}", *(f"{abs(frequency_response(n, fi)):.4g}" for n in names)) for fi in f),
                 keys=1)


def error_table(rates: list[float]) -> Table:
    """Worst digital error (%) in each weighting's band per sample rate, and the minimum rate."""
    return Table(
        f"worst digital error in each weighting's band; min rate keeps it <= {100 * DEFAULT_MAX_ERROR:g} %",
        (Column("weighting", "left"), Column("band (Hz)", "left"), *(Column(f"error (%)\n{r:g} Hz") for r in rates),
         Column("min rate\n(Hz)")),
        tuple((name, f"{w.band_hz[0]:g}-{w.band_hz[1]:g}", *(f"{100 * digital_error(name, r):.3g}" for r in rates),
               f"{min_sample_rate(name):.0f}") for name, w in WEIGHTINGS.items()),
        keys=1)


def draw(path: str) -> None:
    """Log-log magnitudes of every weighting with the Nb/rev band shaded (PNG, Agg)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 5.5), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    f = np.geomspace(0.01, 1000.0, 1200)
    ax.axvspan(*NB_REV_BAND_HZ, color="0.85", label="Nb/rev band 15-30 Hz")
    for i, (name, w) in enumerate(WEIGHTINGS.items()):
        style = dict(color="k", ls="--") if name == "band" else dict(color=f"C{i}")
        ax.loglog(f, np.abs(frequency_response(name, f)), label=f"{name}: {w.description}", lw=1.3, **style)
    ax.set_ylim(1e-3, 2.0)
    ax.set_xlim(f[0], f[-1])
    ax.grid(True, which="both", lw=0.3)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("|W(f)|")
    ax.set_title("ISO 2631 / ISO 8041-1 frequency weightings (analog, Annex A)")
    ax.legend(fontsize=7, loc="lower center")
    fig.savefig(path, dpi=120)


def run(args: argparse.Namespace) -> int:
    from hems_vibration.commands.outputs import atomic_file, check_file_output
    from hems_vibration.errors import InputError

    rates = args.sample_rate or [1000.0, 2000.0, 4000.0]
    for r in rates:
        if not (np.isfinite(r) and r > 0):
            raise InputError(f"--sample-rate must be a positive number of Hz, got {r!r}")
    if args.png:
        check_file_output(args.png, "--png")
    tables = [factor_table(), error_table(rates)]
    if args.png:
        with atomic_file(args.png, "--png") as tmp:
            draw(str(tmp))
    print_blocks(tables)  # columns always separated; wide tables split to the terminal (COLUMNS or 100)
    if args.png:
        print(f"wrote {args.png}")
    return 0
