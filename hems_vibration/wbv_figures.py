"""Figures of a whole-body vibration report (PNG, matplotlib Agg): band spectra and running rms.

Both read the report document of :func:`hems_vibration.wbv_report.rating_document`
(the numbers printed on them are the document's) plus the arrays it does not hold
(the band spectra objects, the running rms history).

One-third-octave bands are labelled with their *nominal* centres (IEC 61260-1 /
ISO 266: 0.5, 0.63, 0.8, 1, 1.25 ... 80 Hz), not the exact ``10^(n/10)`` (0.501,
25.1, 79.4) a meter never prints; band rms is on a log axis because Nb/rev tones
are orders of magnitude above the rest of the spectrum.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hems_vibration.bands import BandSpectrum

__all__ = ["R10", "draw_running_rms", "draw_spectra", "nominal_band_label"]

#: ISO 3 R10 preferred numbers: the nominal centres of the one-third-octave bands of a decade
R10 = ("1", "1.25", "1.6", "2", "2.5", "3.15", "4", "5", "6.3", "8")

#: points per curve of the running rms figure (decimated by striding; the MTVV is marked exactly)
_MAX_POINTS = 20000


def nominal_band_label(band_n: int) -> str:
    """Nominal centre of one-third-octave band ``n`` (exact centre ``10^(n/10)`` Hz), as printed."""
    decade, i = divmod(int(band_n), 10)
    value = float(R10[i]) * 10.0**decade
    return f"{value:.3g}" if value < 1 else f"{value:g}"


def _figure(n_panels: int, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, height * n_panels + 0.8), layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.subplots(n_panels, 1, squeeze=False)[:, 0]


def _title(c: Mapping[str, Any]) -> str:
    axis = f" ({c['axis']})" if c.get("axis") else ""
    return f"{c['channel']}{axis}: {c['weighting']}, k = {c['k']:g}"


def draw_spectra(path: str | Path, doc: Mapping[str, Any], spectra: Sequence[tuple[BandSpectrum, BandSpectrum]]) -> None:
    """One panel per channel (unweighted and weighted band rms, log axis) and one of the vector sum.

    The vector sum's band rms is ``sqrt(sum over x, y, z of (k W band rms)^2)``: band
    powers of the axes add, as their a_w^2 do.
    """
    chans = doc["channels"]
    axes_map = doc["assessment"]["axes"]
    with_vs = doc["assessment"]["vector_sum"] is not None
    fig, axs = _figure(len(chans) + int(with_vs), 2.4)
    first = spectra[0][0]
    x = np.arange(len(first.band_n))
    labels = [nominal_band_label(n) for n in first.band_n]
    positive = [v for unw, wtd in spectra for v in (*unw.rms, *wtd.rms) if np.isfinite(v) and v > 0]
    floor = 10.0 ** np.floor(np.log10(max(min(positive), 1e-300) if positive else 1e-6))
    panels: list[tuple[str, np.ndarray | None, np.ndarray]] = []
    for c, (unw, wtd) in zip(chans, spectra):
        panels.append((f"{_title(c)}: a_w = {c['aw']:.4g} m/s$^2$", unw.rms, wtd.rms))
    if with_vs:
        idx = {c["channel"]: j for j, c in enumerate(chans)}
        vs = np.sqrt(sum(np.nan_to_num(spectra[idx[axes_map[a]]][1].rms) ** 2 for a in ("x", "y", "z")))
        panels.append((f"vector sum of the weighted bands: a_v = {doc['assessment']['vector_sum']:.4g} m/s$^2$",
                       None, vs))
    for ax, (title, unw_rms, wtd_rms) in zip(axs, panels):
        if unw_rms is not None:
            ax.bar(x - 0.2, np.where(np.isfinite(unw_rms), unw_rms, np.nan) - floor, bottom=floor, width=0.4,
                   label="unweighted", color="0.65")
            ax.bar(x + 0.2, np.where(np.isfinite(wtd_rms), wtd_rms, np.nan) - floor, bottom=floor, width=0.4,
                   label="weighted (k included)", color="C0")
        else:
            ax.bar(x, wtd_rms - floor, bottom=floor, width=0.6, label="weighted (k included)", color="C3")
        ax.set_yscale("log")
        ax.set_ylim(bottom=floor)
        ax.set_xlim(-0.6, len(x) - 0.4)
        ax.set_xticks(x, labels, rotation=90, fontsize=7)
        ax.set_ylabel("band rms (m/s$^2$)", fontsize=8)
        ax.grid(axis="y", which="major", color="0.85")
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=7, loc="upper left")
    axs[-1].set_xlabel("one-third-octave band, nominal centre frequency (Hz)")
    fig.suptitle(f"{Path(doc['file']).name}: one-third-octave band rms", fontsize=10)
    fig.savefig(str(path), dpi=100)


def draw_running_rms(path: str | Path, doc: Mapping[str, Any], history: Any) -> None:
    """Running rms (tau = 1 s) per channel and of the vector sum, MTVV marked, start-up shaded."""
    chans = doc["channels"]
    with_vs = history.vector_sum is not None
    fig, axs = _figure(len(chans) + int(with_vs), 1.9)
    t = history.time_s
    step = max(1, len(t) // _MAX_POINTS)
    startup = float(doc["measurement"]["startup_s"])
    settle = float(doc["measurement"]["settle_s"])
    series = [(f"{_title(c)}", "a_w", history.rms[c["channel"]], c["aw"], history.peak(c["channel"]))
              for c in chans]
    if with_vs:
        series.append(("vector sum of x, y, z", "a_v", history.vector_sum, doc["assessment"]["vector_sum"],
                       history.peak(None)))
    for ax, (title, name, y, aw, (mtvv, t_mtvv)) in zip(axs, series):
        ax.axvspan(0.0, startup, color="0.88", label=f"start-up ({startup:g} s: filter lead-in, window filling)")
        if settle > 0:
            ax.axvspan(0.0, settle, color="none", hatch="//", edgecolor="0.6", label=f"settling, not rated ({settle:g} s)")
        ax.plot(t[::step], y[::step], color="C0", lw=0.8, label="running rms")
        ax.axhline(aw, color="0.3", ls="--", lw=0.8, label=f"{name} {aw:.4g} (whole rated time)")
        ax.plot([t_mtvv], [mtvv], "v", color="C3", ms=7, label=f"MTVV {mtvv:.4g} at {t_mtvv:.4g} s")
        ax.set_xlim(0.0, float(t[-1]) if len(t) else 1.0)
        ax.set_ylim(bottom=0.0, top=max(mtvv * 1.75, 1e-12))  # headroom: the legend sits above the curve
        ax.set_ylabel("m/s$^2$", fontsize=8)
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=7, loc="upper center", ncol=2, framealpha=0.9)
    axs[-1].set_xlabel("time from the start of the record (s)")
    fig.suptitle(f"{Path(doc['file']).name}: running rms, linear, tau = 1 s", fontsize=10)
    fig.savefig(str(path), dpi=100)
