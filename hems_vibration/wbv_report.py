"""Whole-body vibration report of one measurement: one document, as JSON, CSV and an offline HTML page.

What a whole-body-vibration meter's report holds (ISO 2631-1:1997 clause 6-8, EU
2002/44/EC): the measurement (file, channels, duration, sample rate, units), the
settings (posture, weighting and k per axis), the per-axis results (a_w, MTVV,
VDV, crest factor and the validity ratios of 6.3.3, MSDV on z), the assessment
(vector sum a_v for comfort, dominant axis for health), the daily exposure of
the tasks with the EU action/limit verdicts and the time to reach each, and the
figures (:mod:`hems_vibration.wbv_figures`).

:func:`rating_document` builds the document (plain JSON types, NaN as None) from
the core results; ``rate --json`` writes it as it is and ``rate --report DIR``
writes it with its CSV tables, figures and ``index.html``. The page is rendered
from the document alone: every number in it is a value of the JSON, marked
``<span class="num" data-key="PATH" data-fmt="...">`` so that a test (or a reader)
can check it against ``report.json``.
"""

from __future__ import annotations

import csv
import dataclasses
import html
import io
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hems_vibration import iso2631
from hems_vibration.bands import BandSpectrum
from hems_vibration.rating_stream import LEAD_IN_S, ChannelRating
from hems_vibration.weighting import digital_sos, steady_state_zi

__all__ = ["FIGURES", "Measurement", "RunningHistory", "axis_values", "csv_tables", "json_safe", "render_html",
           "rating_document", "running_history", "validity_text", "write_report"]

#: figure files of a report directory and their captions
FIGURES = (
    ("spectra.png", "One-third-octave band rms per axis, unweighted and weighted (k included), "
                    "and the vector sum of the weighted bands; nominal band centres."),
    ("running_rms.png", "Running rms (linear, tau = 1 s) per axis and of the vector sum, MTVV marked, "
                        "the start-up window shaded; dashed: a_w of the whole rated time."),
)


@dataclass(frozen=True)
class Measurement:
    """What was rated: ``samples`` per channel at ``sample_rate_hz``; ``units`` as read (data in m/s^2 after)."""

    file: str
    channels: tuple[str, ...]
    samples: int
    sample_rate_hz: float
    units: str
    settle_s: float = 0.0

    @property
    def duration_s(self) -> float:
        return self.samples / self.sample_rate_hz


def json_safe(value: Any) -> Any:
    """Plain JSON types: non-finite floats as None, arrays and tuples as lists, mappings as dicts."""
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    return value


def axis_values(plan: iso2631.AxisPlan, ratings: Sequence[ChannelRating]) -> list[iso2631.AxisValues]:
    """The assessment's view of the ratings (MSDV as rated: Wf, k = 1)."""
    return [iso2631.AxisValues(r.channel, plan.setting(r.channel).axis, r.weighting, r.k, r.aw, r.vdv, r.msdv)
            for r in ratings]


# --- running rms history (figures) ---------------------------------------------------------------

@dataclass(frozen=True)
class RunningHistory:
    """Linear running rms (tau = 1 s, ISO 2631-1 Eq. 2) of every rated sample, weighted, times k.

    ``time_s[i]``: time of rated sample ``i`` from the start of the record (the settling
    ``settle_s`` before it is not rated); ``rms``: channel -> running rms (m/s^2);
    ``vector_sum``: ``sqrt(sum of the three axes' running mean squares)`` (None unless
    one channel per axis). The same filter start as the streaming rater (the lead-in
    mean), so ``max(rms[c])`` is that channel's MTVV.
    """

    time_s: np.ndarray
    rms: Mapping[str, np.ndarray]
    vector_sum: np.ndarray | None

    def peak(self, channel: str | None = None) -> tuple[float, float]:
        """(MTVV m/s^2, time s) of a channel, or of the vector sum for None."""
        x = self.vector_sum if channel is None else self.rms[channel]
        i = int(np.argmax(x))
        return float(x[i]), float(self.time_s[i])


def running_history(data: np.ndarray, sample_rate_hz: float, ratings: Sequence[ChannelRating],
                    axes: Mapping[str, str], settle_s: float = 0.0, lead_in_s: float = LEAD_IN_S) -> RunningHistory:
    """Running rms of ``data`` [channels x samples] (m/s^2) as rated in ``ratings`` (weighting, k).

    Whole-record filtering (``sosfilt`` started in the steady state of the lead-in mean,
    as :class:`hems_vibration.rating_stream.StreamingRater` does) and
    :func:`hems_vibration.iso2631.running_rms`: a second path to the rater's MTVV.
    ``axes``: axis -> channel of the assessment (for the vector sum).
    """
    fs = float(sample_rate_hz)
    n = data.shape[1]
    lead = min(n, max(1, int(round(lead_in_s * fs))))
    skip = int(round(settle_s * fs))
    from scipy import signal  # imported on use: see weighting._sosfilt_in_place

    rms: dict[str, np.ndarray] = {}
    for j, r in enumerate(ratings):
        sos = digital_sos(r.weighting, fs)
        x = data[j]
        zi = steady_state_zi(sos, np.array([np.mean(x[:lead])]))[:, :, 0]
        y, _ = signal.sosfilt(sos, x, zi=zi)
        rms[r.channel] = iso2631.running_rms(r.k * y[skip:], fs)
    vs = None
    if all(a in axes for a in iso2631.AXES):
        vs = np.sqrt(sum(rms[axes[a]] ** 2 for a in iso2631.AXES))
    return RunningHistory((skip + np.arange(n - skip)) / fs, rms, vs)


# --- the document ------------------------------------------------------------------------------

def validity_text(r: ChannelRating) -> str:
    """ISO 2631-1 6.3.3 in words: whether the basic (rms) method holds, and what to report if not."""
    mr, vr = iso2631.validity_ratios(r.aw, r.mtvv, r.vdv, r.exposure_s)
    why = []
    if r.flags.crest_factor_above_9:
        why.append(f"crest factor {r.crest_factor:.3g} > {iso2631.CREST_FACTOR_LIMIT:g}")
    if r.flags.mtvv_ratio_above_1_5:
        why.append(f"MTVV/a_w {mr:.3g} > {iso2631.MTVV_RATIO_LIMIT:g}")
    if r.flags.vdv_ratio_above_1_75:
        why.append(f"VDV/(a_w T^1/4) {vr:.3g} > {iso2631.VDV_RATIO_LIMIT:g}")
    if not why:
        return "basic method valid"
    return "; ".join(why) + ": the basic (rms) method may underestimate; assess with MTVV and VDV"


def _bands(unweighted: BandSpectrum, weighted: BandSpectrum, r: ChannelRating) -> dict[str, Any]:
    return {"band_n": unweighted.band_n, "centre_hz": unweighted.centre_hz,
            "unweighted_rms": unweighted.rms, "weighted_rms": weighted.rms,
            "weighted_with": f"{r.weighting} k={r.k:g} (analog, FFT)"}


def _channel(r: ChannelRating, s: iso2631.AxisSetting, spectra: tuple[BandSpectrum, BandSpectrum] | None,
             history: RunningHistory | None) -> dict[str, Any]:
    d = dataclasses.asdict(r)
    for key in ("gaps", "gap_s", "a8"):  # a8: A(8) belongs to the day (exposure), not to the record
        d.pop(key)
    mr, vr = iso2631.validity_ratios(r.aw, r.mtvv, r.vdv, r.exposure_s)
    d.update(axis=s.axis, source=s.source, comfort=list(r.comfort), mtvv_ratio=mr, vdv_ratio=vr,
             msdv=r.msdv if s.axis == "z" else None,  # ISO 2631-1 Annex D: vertical (z) only
             flags={**dataclasses.asdict(r.flags), "basic_method_valid": r.flags.basic_method_valid},
             validity=validity_text(r))
    if history is not None:
        d["mtvv_time_s"] = history.peak(r.channel)[1]
    if spectra is not None:
        d["bands"] = _bands(*spectra, r)
    return d


def _exposure(plan: iso2631.AxisPlan, values: Sequence[iso2631.AxisValues], measured_s: float,
              tasks: Sequence[iso2631.Task]) -> dict[str, Any]:
    aw, vdv, notes = iso2631.eu_axis_values(values)
    base = {"tasks": [{"label": t.label, "duration_s": t.duration_s} for t in tasks],
            "total_s": float(sum(t.duration_s for t in tasks)), "measured_s": measured_s,
            "action_a8": iso2631.EU_ACTION_A8, "limit_a8": iso2631.EU_LIMIT_A8,
            "action_vdv": iso2631.EU_ACTION_VDV, "limit_vdv": iso2631.EU_LIMIT_VDV,
            "eu_factors": {a: {"weighting": f.weighting, "k": f.k} for a, f in iso2631.EU_AXIS_FACTORS.items()}}
    if plan.posture == "recumbent":
        notes += ("the directive's A(8) is defined for seated and standing workers: indicative for a recumbent "
                  "person",)
    if not aw:
        return {**base, "a8": None, "vdv": None, "verdict": "no EU value: no axis weighted as the directive needs",
                "notes": list(notes)}
    d = iso2631.daily_exposure_eu(aw, vdv, measured_s, tasks)
    verdict = ("above the EU exposure limit value" if d.eu.exceeds_limit else
               "above the EU exposure action value" if d.eu.exceeds_action else "below the EU exposure action value")
    return {**base, "eu_aw_by_axis": aw, "eu_vdv_by_axis": vdv, "a8_by_axis": dict(d.a8_by_axis), "a8": d.a8,
            "a8_axis": d.a8_axis, "vdv_by_axis": dict(d.vdv_by_axis), "vdv": d.vdv, "vdv_axis": d.vdv_axis,
            "exceeds_action": d.eu.exceeds_action, "exceeds_limit": d.eu.exceeds_limit, "verdict": verdict,
            "time_to_action_a8_s": d.time_to_action_a8_s, "time_to_limit_a8_s": d.time_to_limit_a8_s,
            "time_to_action_vdv_s": d.time_to_action_vdv_s, "time_to_limit_vdv_s": d.time_to_limit_vdv_s,
            "notes": list(notes)}


def rating_document(m: Measurement, plan: iso2631.AxisPlan, ratings: Sequence[ChannelRating],
                    spectra: Sequence[tuple[BandSpectrum, BandSpectrum]] | None = None,
                    tasks: Sequence[iso2631.Task] = (), history: RunningHistory | None = None,
                    notices: Sequence[str] = ()) -> dict[str, Any]:
    """The report document (plain JSON types) of rated ``ratings`` under ``plan``, for the day of ``tasks``."""
    values = axis_values(plan, ratings)
    a = iso2631.assess(plan, values)
    measured_s = ratings[0].exposure_s if ratings else 0.0
    notes = list(plan.notices) + list(notices)
    if not tasks:
        notes.append("no --exposure given: no daily A(8), daily VDV or EU verdict (give --exposure DURATION per "
                     "task of the day, e.g. --exposure 2h30m)")
    assessment: dict[str, Any] = {
        "kind": a.kind, "value": a.value, "vector_sum": a.vector_sum, "dominant_axis": a.dominant_axis,
        "dominant_aw": a.dominant_aw, "comfort": list(a.comfort), "msdv_z": a.msdv_z, "axes": dict(a.axes),
        "notes": list(a.notes)}
    if history is not None and history.vector_sum is not None:
        assessment["vector_sum_mtvv"], assessment["vector_sum_mtvv_time_s"] = history.peak(None)
    spectra_list = list(spectra) if spectra is not None else [None] * len(ratings)
    doc = {
        # the first keys as `rate --json` always had them
        "file": m.file, "sample_rate_hz": m.sample_rate_hz, "samples": m.samples, "units": m.units,
        "settle_s": m.settle_s,
        "measurement": {"file": m.file, "channels": list(m.channels), "samples": m.samples,
                        "duration_s": m.duration_s, "sample_rate_hz": m.sample_rate_hz, "units": m.units,
                        "rated_s": measured_s, "settle_s": m.settle_s,
                        "startup_s": ratings[0].startup_s if ratings else 0.0},
        "settings": {"posture": plan.posture, "posture_assumed": plan.assumed, "assessment": plan.assessment,
                     "axes": [dataclasses.asdict(s) for s in plan.settings]},
        "channels": [_channel(r, plan.setting(r.channel), sp, history) for r, sp in zip(ratings, spectra_list)],
        "assessment": assessment,
        "exposure": _exposure(plan, values, measured_s, tasks) if tasks else None,
        "validity_limits": {"crest_factor": iso2631.CREST_FACTOR_LIMIT, "mtvv_ratio": iso2631.MTVV_RATIO_LIMIT,
                            "vdv_ratio": iso2631.VDV_RATIO_LIMIT},
        "notices": notes,
    }
    return json_safe(doc)


# --- CSV -------------------------------------------------------------------------------------------

RESULT_COLUMNS = ("channel", "axis", "weighting", "k", "exposure_s", "aw", "mtvv", "mtvv_time_s", "vdv", "peak",
                  "crest_factor", "mtvv_ratio", "vdv_ratio", "msdv", "validity")


def csv_tables(doc: Mapping[str, Any]) -> dict[str, str]:
    """``results.csv`` (one row per channel, SI units) and ``bands.csv`` (one row per band and channel)."""
    def text(rows: list[list[Any]]) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerows([["" if v is None else (repr(v) if isinstance(v, float) else v) for v in row] for row in rows])
        return buf.getvalue()

    results = [list(RESULT_COLUMNS)] + [[c.get(k) for k in RESULT_COLUMNS] for c in doc["channels"]]
    bands = [["channel", "band_n", "centre_hz", "unweighted_rms", "weighted_rms"]]
    for c in doc["channels"]:
        b = c.get("bands")
        if b:
            bands += [[c["channel"], *row] for row in zip(b["band_n"], b["centre_hz"], b["unweighted_rms"],
                                                           b["weighted_rms"])]
    return {"results.csv": text(results), "bands.csv": text(bands)}


# --- HTML ------------------------------------------------------------------------------------------

def _get(doc: Mapping[str, Any], key: str) -> Any:
    v: Any = doc
    for part in key.split("/"):
        v = v[int(part)] if isinstance(v, list) else v[part]
    return v


def format_number(value: float, fmt: str) -> str:
    """How the page shows a number: ``fmt`` a format spec; ``h:SPEC`` shows seconds in hours."""
    if fmt.startswith("h:"):
        return format(value / 3600.0, fmt[2:])
    return format(value, fmt)


def _num(doc: Mapping[str, Any], key: str, fmt: str = ".4g") -> str:
    v = _get(doc, key)
    if v is None:
        return '<span class="none">&ndash;</span>'
    if isinstance(v, float) and math.isinf(v):
        return '<span class="none">never</span>'
    return f'<span class="num" data-key="{html.escape(key)}" data-fmt="{fmt}">{format_number(v, fmt)}</span>'


_UNITS = {"ms2": 'm/s<sup class="unit">2</sup>', "ms175": 'm/s<sup class="unit">1.75</sup>',
          "ms15": 'm/s<sup class="unit">1.5</sup>'}

_CSS = """
body{font-family:system-ui,sans-serif;margin:2em auto;max-width:72em;padding:0 1em;color:#222}
h1{font-size:1.4em;border-bottom:2px solid #333}h2{font-size:1.1em;margin-top:1.6em}
table{border-collapse:collapse;margin:.5em 0;font-size:.92em}
td,th{border:1px solid #bbb;padding:.2em .5em;text-align:right}
th{background:#eee}th[scope=row]{text-align:left;background:#f6f6f6}td.t{text-align:left}
.verdict{font-weight:bold;padding:.4em .8em;display:inline-block;border-radius:.3em}
.ok{background:#d8f0d8}.action{background:#ffe8a8}.limit{background:#f8c0c0}
.notice{background:#fff6d8;border-left:4px solid #e0b000;padding:.3em .8em;margin:.3em 0}
img{max-width:100%;border:1px solid #ccc}figcaption{font-size:.9em;color:#555}
"""


def render_html(doc: Mapping[str, Any], figures: Sequence[tuple[str, str]] = FIGURES) -> str:
    """The report page: self-contained (inline CSS, no script, no network), figures as relative PNG files."""
    e = html.escape
    m, s = doc["measurement"], doc["settings"]
    out = ['<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">',
           f"<title>Whole-body vibration report: {e(Path(m['file']).name)}</title><style>{_CSS}</style></head><body>",
           "<h1>Whole-body vibration report</h1>",
           "<p>Evaluated per ISO 2631-1:1997 (basic method, running rms, VDV) and the daily exposure per "
           "EU Directive 2002/44/EC.</p>"]
    out.append("<h2>Measurement</h2><table>")
    out.append(f'<tr><th scope="row">file</th><td class="t">{e(m["file"])}</td></tr>')
    out.append(f'<tr><th scope="row">channels</th><td class="t">{e(", ".join(m["channels"]))}</td></tr>')
    out.append(f'<tr><th scope="row">duration</th><td>{_num(doc, "measurement/duration_s", ".6g")} s</td></tr>')
    out.append(f'<tr><th scope="row">samples</th><td>{_num(doc, "measurement/samples", "d")}</td></tr>')
    out.append(f'<tr><th scope="row">sample rate</th><td>{_num(doc, "measurement/sample_rate_hz", ".6g")} Hz</td></tr>')
    out.append(f'<tr><th scope="row">units of the file</th><td class="t">{e(m["units"])}</td></tr>')
    out.append(f'<tr><th scope="row">rated</th><td>{_num(doc, "measurement/rated_s", ".6g")} s</td></tr>')
    out.append(f'<tr><th scope="row">left out (settling)</th><td>{_num(doc, "measurement/settle_s", ".6g")} s</td></tr>')
    out.append(f'<tr><th scope="row">start-up (filter lead-in)</th>'
               f'<td>{_num(doc, "measurement/startup_s", ".6g")} s</td></tr></table>')

    out.append("<h2>Settings</h2>")
    out.append(f"<p>Posture <b>{e(s['posture'])}</b>{' (assumed: none was given)' if s['posture_assumed'] else ''}"
               f"; assessment: <b>{e(s['assessment'])}</b> "
               f"({'dominant axis of k a_w' if s['assessment'] == 'health' else 'vector sum a_v'}).</p>")
    out.append('<table><tr><th>channel</th><th>axis</th><th>weighting</th><th>k</th><th>from</th></tr>')
    for i, a in enumerate(s["axes"]):
        out.append(f'<tr><th scope="row">{e(a["channel"])}</th><td class="t">{e(a["axis"] or "none")}</td>'
                   f'<td class="t">{e(a["weighting"])}</td><td>{_num(doc, f"settings/axes/{i}/k", "g")}</td>'
                   f'<td class="t">{e(a["source"])}</td></tr>')
    out.append("</table>")
    for n in doc["notices"]:
        out.append(f'<p class="notice">{e(n)}</p>')

    out.append("<h2>Results per axis</h2><table><tr><th>channel</th><th>axis</th>"
               f"<th>a<sub>w</sub> {_UNITS['ms2']}</th><th>MTVV {_UNITS['ms2']}</th><th>at s</th>"
               f"<th>VDV {_UNITS['ms175']}</th><th>peak {_UNITS['ms2']}</th><th>crest factor</th>"
               f"<th>MTVV/a<sub>w</sub></th><th>VDV/(a<sub>w</sub>T<sup class=\"unit\">1/4</sup>)</th>"
               f"<th>MSDV<sub>z</sub> {_UNITS['ms15']}</th><th>basic method</th></tr>")
    for i, c in enumerate(doc["channels"]):
        p = f"channels/{i}/"
        at = _num(doc, p + "mtvv_time_s", ".4g") if "mtvv_time_s" in c else '<span class="none">&ndash;</span>'
        out.append(f'<tr><th scope="row">{e(c["channel"])}</th><td class="t">{e(c["axis"] or "none")}</td>'
                   f"<td>{_num(doc, p + 'aw')}</td><td>{_num(doc, p + 'mtvv')}</td><td>{at}</td>"
                   f"<td>{_num(doc, p + 'vdv')}</td><td>{_num(doc, p + 'peak')}</td>"
                   f"<td>{_num(doc, p + 'crest_factor', '.3g')}</td><td>{_num(doc, p + 'mtvv_ratio', '.3g')}</td>"
                   f"<td>{_num(doc, p + 'vdv_ratio', '.3g')}</td><td>{_num(doc, p + 'msdv')}</td>"
                   f'<td class="t">{"valid" if c["flags"]["basic_method_valid"] else "may underestimate"}</td></tr>')
    out.append("</table>")
    for i, c in enumerate(doc["channels"]):
        f, p = c["flags"], f"channels/{i}/"
        why = [f"{label} {_num(doc, p + key, '.3g')} &gt; {_num(doc, 'validity_limits/' + key, 'g')}"
               for flag, label, key in (("crest_factor_above_9", "crest factor", "crest_factor"),
                                        ("mtvv_ratio_above_1_5", "MTVV/a<sub>w</sub>", "mtvv_ratio"),
                                        ("vdv_ratio_above_1_75", "VDV/(a<sub>w</sub>T<sup class=\"unit\">1/4</sup>)",
                                         "vdv_ratio")) if f[flag]]
        if why:
            out.append(f'<p class="notice">{e(c["channel"])}: {"; ".join(why)}: the basic (rms) method may '
                       "underestimate the effect of this vibration (ISO 2631-1 6.3.3); assess it with the MTVV and "
                       "the VDV.</p>")

    a = doc["assessment"]
    out.append("<h2>Assessment</h2><table>")
    out.append(f'<tr><th scope="row">vector sum a<sub>v</sub> {_UNITS["ms2"]}</th>'
               f'<td>{_num(doc, "assessment/vector_sum")}</td></tr>')
    if "vector_sum_mtvv" in a:
        out.append(f'<tr><th scope="row">MTVV of the vector sum {_UNITS["ms2"]}</th>'
                   f'<td>{_num(doc, "assessment/vector_sum_mtvv")}</td></tr>')
    out.append(f'<tr><th scope="row">dominant axis (k a<sub>w</sub>)</th><td class="t">'
               f'{e(a["dominant_axis"] or "none")}</td></tr>')
    out.append(f'<tr><th scope="row">dominant k a<sub>w</sub> {_UNITS["ms2"]}</th>'
               f'<td>{_num(doc, "assessment/dominant_aw")}</td></tr>')
    out.append(f'<tr><th scope="row">assessed value ({e(a["kind"])}) {_UNITS["ms2"]}</th>'
               f'<td>{_num(doc, "assessment/value")}</td></tr>')
    out.append(f'<tr><th scope="row">comfort of a<sub>v</sub> (ISO 2631-1 Annex C)</th><td class="t">'
               f'{e("; ".join(a["comfort"]) or "none")}</td></tr>')
    out.append(f'<tr><th scope="row">MSDV<sub>z</sub> {_UNITS["ms15"]}</th><td>{_num(doc, "assessment/msdv_z")}</td>'
               "</tr></table>")
    for n in a["notes"]:
        out.append(f'<p class="notice">{e(n)}</p>')

    out.append("<h2>Daily exposure (EU 2002/44/EC)</h2>")
    x = doc["exposure"]
    if x is None:
        out.append("<p>Not assessed: no daily exposure was given.</p>")
    else:
        out.append("<table><tr><th>task</th><th>duration h</th></tr>")
        for i, t in enumerate(x["tasks"]):
            out.append(f'<tr><th scope="row">{e(t["label"])}</th><td>{_num(doc, f"exposure/tasks/{i}/duration_s", "h:.4g")}'
                       "</td></tr>")
        out.append(f'<tr><th scope="row">day</th><td>{_num(doc, "exposure/total_s", "h:.4g")}</td></tr></table>')
        if x["a8"] is not None:
            cls = "limit" if x["exceeds_limit"] else "action" if x["exceeds_action"] else "ok"
            out.append(f'<p><span class="verdict {cls}">{e(x["verdict"])}</span></p>')
            out.append(f'<table><tr><th></th><th>value</th><th>axis</th><th>action value</th><th>limit value</th>'
                       f'<th>daily time to action h</th><th>daily time to limit h</th></tr>')
            out.append(f'<tr><th scope="row">A(8) {_UNITS["ms2"]}</th><td>{_num(doc, "exposure/a8")}</td>'
                       f'<td class="t">{e(x["a8_axis"])}</td><td>{_num(doc, "exposure/action_a8", "g")}</td>'
                       f'<td>{_num(doc, "exposure/limit_a8", "g")}</td>'
                       f'<td>{_num(doc, "exposure/time_to_action_a8_s", "h:.4g")}</td>'
                       f'<td>{_num(doc, "exposure/time_to_limit_a8_s", "h:.4g")}</td></tr>')
            out.append(f'<tr><th scope="row">daily VDV {_UNITS["ms175"]}</th><td>{_num(doc, "exposure/vdv")}</td>'
                       f'<td class="t">{e(x["vdv_axis"])}</td><td>{_num(doc, "exposure/action_vdv", "g")}</td>'
                       f'<td>{_num(doc, "exposure/limit_vdv", "g")}</td>'
                       f'<td>{_num(doc, "exposure/time_to_action_vdv_s", "h:.4g")}</td>'
                       f'<td>{_num(doc, "exposure/time_to_limit_vdv_s", "h:.4g")}</td></tr></table>')
            out.append(f'<table><tr><th>axis</th><th>EU factor k</th><th>k a<sub>w</sub> {_UNITS["ms2"]}</th>'
                       f'<th>A<sub>j</sub>(8) {_UNITS["ms2"]}</th><th>daily VDV<sub>j</sub> {_UNITS["ms175"]}</th></tr>')
            for ax in x["a8_by_axis"]:
                out.append(f'<tr><th scope="row">{e(ax)}</th><td>{_num(doc, f"exposure/eu_factors/{ax}/k", "g")}</td>'
                           f'<td>{_num(doc, f"exposure/eu_aw_by_axis/{ax}")}</td>'
                           f'<td>{_num(doc, f"exposure/a8_by_axis/{ax}")}</td>'
                           f'<td>{_num(doc, f"exposure/vdv_by_axis/{ax}")}</td></tr>')
            out.append("</table>")
        else:
            out.append(f"<p>{e(x['verdict'])}</p>")
        for n in x["notes"]:
            out.append(f'<p class="notice">{e(n)}</p>')

    if figures:
        out.append("<h2>Figures</h2>")
        for name, caption in figures:
            out.append(f'<figure><img src="{e(name)}" alt="{e(caption)}"><figcaption>{e(caption)}</figcaption></figure>')
    out.append("</body></html>\n")
    return "\n".join(out)


def write_report(directory: str | Path, doc: Mapping[str, Any], history: RunningHistory | None,
                 spectra: Sequence[tuple[BandSpectrum, BandSpectrum]], option: str = "--report") -> list[Path]:
    """``report.json``, ``results.csv``, ``bands.csv``, the figures and ``index.html`` into ``directory``.

    Every file is written to a staging directory first and moved in only once all are
    complete (:func:`hems_vibration.commands.outputs.atomic_files_in`).
    """
    from hems_vibration import wbv_figures
    from hems_vibration.commands.outputs import atomic_files_in

    names = ["report.json", *csv_tables(doc), *(f for f, _ in FIGURES), "index.html"]
    with atomic_files_in(directory, option, create=True) as stage:
        (stage / "report.json").write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n", encoding="utf-8")
        for name, text in csv_tables(doc).items():
            (stage / name).write_text(text, encoding="utf-8")
        wbv_figures.draw_spectra(stage / "spectra.png", doc, spectra)
        wbv_figures.draw_running_rms(stage / "running_rms.png", doc, history)
        (stage / "index.html").write_text(render_html(doc), encoding="utf-8")
    return [Path(directory) / n for n in names]
