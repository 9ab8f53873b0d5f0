"""Ranking figures (matplotlib, Agg backend): what the paper shows and what explains it.

- :func:`plot_vi_per_layout`: VI of every layout, nominal vs modified plant,
  normalised by the nominal baseline, and each subject's a_w (paper Fig. 11 kind);
- :func:`plot_best_per_cost`: the best layout per cost matrix and plant (Fig. 12 kind);
- :func:`plot_cabin_best`: top view of the cabin, every subject where it sits in the best layout;
- :func:`plot_floor_map`: top view of the floor's Nb/rev vertical acceleration at
  every attachment point with no cabin subject (the map that explains the ranking).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hems_vibration.layouts.study import StudyResult

__all__ = ["plot_vi_per_layout", "plot_best_per_cost", "plot_cabin_best", "plot_floor_map", "write_figures",
           "vi_per_layout_figure", "best_per_cost_figure", "cabin_best_figure", "floor_map_figure",
           "relative_luminance", "text_colour_on", "FIGURE_FILES"]

FIGURE_FILES = {
    "vi_per_layout": "vi_per_layout.png",
    "best_per_cost": "best_per_cost.png",
    "cabin_best": "cabin_best.png",
    "floor_map": "floor_map.png",
}

_ROLE_COLORS = {"pilot": "#4c72b0", "crew": "#55a868", "patient": "#c44e52", "equipment": "#8172b2"}


def _figure(**kw):
    """A figure on its own Agg canvas: no pyplot state, safe in worker threads."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(layout="constrained", **kw)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: str | Path) -> Path:
    out = Path(path)
    fig.savefig(out, dpi=110)
    return out


def relative_luminance(rgb) -> float:
    """WCAG 2 relative luminance of an sRGB colour (components 0-1)."""
    c = np.asarray(rgb, dtype=float)[:3]
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return float(lin @ [0.2126, 0.7152, 0.0722])


def text_colour_on(rgb) -> str:
    """Black or white, whichever contrasts more with the background ``rgb``
    (WCAG contrast ratio; on any background one of them reaches 4.5:1)."""
    lum = relative_luminance(rgb)
    return "k" if (lum + 0.05) / 0.05 >= 1.05 / (lum + 0.05) else "w"


def _xy(pos) -> tuple[float, float]:
    """Top view in body axes (REP 103): the horizontal plot axis is y (drawn
    inverted so that +y, the left side, is on the left), the vertical one x
    (forward, nose up)."""
    return float(pos[1]), float(pos[0])


def vi_per_layout_figure(result: StudyResult, cost_index: int = 0, condition_index: int = 0):
    """VI/VI0 bars per layout and plant at the condition's phases with the
    p5-p95 whiskers over the sampled phase sets; P(best) per layout and plant;
    each subject's a_w. Returns the matplotlib Figure."""
    st = result.study
    cost = st.costs[cost_index]
    cond = st.conditions[condition_index]
    L = len(st.layouts)
    ids = [st.layouts.layout_id(i) for i in range(L)]
    x = np.arange(L)
    n_p = len(st.plants)
    width = 0.8 / n_p
    rankings = [result.ranking(pl.plant_id, cond.condition_id, cost.cost_id) for pl in st.plants]
    robust = all(r.robustness is not None and r.robustness.n_samples > 0 for r in rankings)
    fig = _figure(figsize=(max(7.5, 0.7 * L + 3), 10.0 if robust else 7.5))
    axes = fig.subplots(3 if robust else 2, 1, sharex=True,
                        gridspec_kw={"height_ratios": [3, 1.4, 2] if robust else [3, 2]})
    ax, ax_aw = axes[0], axes[-1]
    for p, (plant, r) in enumerate(zip(st.plants, rankings)):
        xp = x + (p - (n_p - 1) / 2) * width
        col = f"C{p}"
        bars = ax.bar(xp, r.vi_norm, width, color=col, label=f"{plant.label or plant.plant_id}: condition's phases")
        bars[r.best].set_edgecolor("k")
        bars[r.best].set_linewidth(1.5)
        bars[r.best].set_hatch("//")
        # the value sits at the bar's foot: the whisker runs through the bar's top half
        tc = text_colour_on(bars[0].get_facecolor())
        for xi, v in zip(xp, r.vi_norm):
            ax.annotate(f"{v:.2f}", (xi, 0), xytext=(0, 3), textcoords="offset points", ha="center", va="bottom",
                        fontsize=7, color=tc, rotation=90 if n_p > 2 else 0)
        if robust:
            rob = r.robustness
            lo, hi = rob.spread[:, 1], rob.spread[:, 3]
            mid = (lo + hi) / 2
            eb = ax.errorbar(xp, mid, yerr=[mid - lo, hi - mid], fmt="none", ecolor="k", elinewidth=1.1, capsize=3,
                             label="p5-p95 over sampled phase sets" if p == n_p - 1 else None)
            eb.lines[2][0].set_gid(f"p5-p95:{plant.plant_id}")
            axes[1].bar(xp, rob.p_best, width, color=col, label=plant.label or plant.plant_id)
            for xi, v in zip(xp, rob.p_best):
                t = axes[1].annotate(f"{v:.2f}", (xi, v), xytext=(0, 2), textcoords="offset points", ha="center",
                                va="bottom", fontsize=7)
                t.set_gid(f"p_best:{plant.plant_id}")
    ax.axhline(1.0, color="0.5", lw=0.8, ls="--")
    ax.set_ylabel(f"VI / VI(nominal {st.layouts.layout_id(st.baseline)})")
    title = (f"Vibration index per layout - cost '{cost.cost_id}' ({cost.label}), condition '{cond.condition_id}'"
             "\nbars: the condition's hub-load phases, hatched: best per plant")
    if robust:
        title += f"; whiskers: p5-p95 over {rankings[0].robustness.n_samples} sampled phase sets"
    else:
        title += "\n(no phase sampling: p5-p95 and P(best) need phase_samples > 0)"
    ax.set_title(title, fontsize=9)
    ax.set_ylim(0, 1.12 * max(float(np.max(r.vi_norm)) for r in rankings) if not robust else
                1.12 * max(float(np.max(r.robustness.spread[:, 3])) for r in rankings))
    ax.legend(fontsize=7, loc="upper left")
    if robust:
        ax_p = axes[1]
        ax_p.set_ylim(0, 1.18)
        ax_p.set_ylabel("P(best)")
        ax_p.set_title(f"P(best): share of the {rankings[0].robustness.n_samples} sampled phase sets in which "
                       "the layout is the best feasible one", fontsize=8)
        ax_p.grid(axis="y", alpha=0.3)
    markers = ["o", "s", "^", "D", "v", "P", "X", "*"]
    subs = st.cabin.subjects
    for p, plant in enumerate(st.plants):
        y = result.aw_primary(p, condition_index)
        for j, s in enumerate(subs):
            ax_aw.plot(x, y[:, j], marker=markers[j % len(markers)], ls="-" if p == 0 else ":",
                       color=f"C{j}", label=s.subject_id if p == 0 else None, ms=4)
    ax_aw.set_ylabel("a_w (m/s²)")
    ax_aw.set_xticks(x, ids)
    ax_aw.set_xlabel("layout  (a_w: solid " + st.plants[0].plant_id +
                     (", dotted " + ", ".join(p.plant_id for p in st.plants[1:]) if n_p > 1 else "") + ")")
    ax_aw.legend(fontsize=7, ncol=min(6, len(subs)))
    ax_aw.grid(alpha=0.3)
    return fig


def plot_vi_per_layout(result: StudyResult, path: str | Path, cost_index: int = 0, condition_index: int = 0) -> Path:
    return _save(vi_per_layout_figure(result, cost_index, condition_index), path)


def best_per_cost_figure(result: StudyResult, condition_index: int = 0):
    """Best layout's VI/VI0 per cost matrix and plant, the layout named on its bar (Figure)."""
    st = result.study
    cond = st.conditions[condition_index]
    n_p = len(st.plants)
    n_c = len(st.costs)
    fig = _figure(figsize=(max(7.0, 1.6 * n_c + 3), 4.8))
    ax = fig.subplots()
    width = 0.8 / n_p
    x = np.arange(n_c)
    for p, plant in enumerate(st.plants):
        vals, labels = [], []
        for cost in st.costs:
            r = result.ranking(plant.plant_id, cond.condition_id, cost.cost_id)
            vals.append(r.vi_norm[r.best])
            labels.append(st.layouts.layout_id(r.best))
        bars = ax.bar(x + (p - (n_p - 1) / 2) * width, vals, width, label=plant.label or plant.plant_id)
        for b, lab in zip(bars, labels):
            ax.annotate(lab, (b.get_x() + b.get_width() / 2, b.get_height()), ha="center", va="bottom",
                        fontsize=8, xytext=(0, 2), textcoords="offset points")
    ax.axhline(1.0, color="0.5", lw=0.8, ls="--", label=f"nominal baseline {st.layouts.layout_id(st.baseline)}")
    ax.set_xticks(x, [f"{c.cost_id}\n({c.label})" for c in st.costs], fontsize=8)
    ax.set_ylabel("best VI / VI(nominal baseline)")
    ax.set_title(f"Best layout per cost matrix — condition '{cond.condition_id}'", fontsize=10)
    # below the axes: inside, the legend covers the labels of the tallest bars
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncol=n_p + 1, fontsize=8)
    return fig


def plot_best_per_cost(result: StudyResult, path: str | Path, condition_index: int = 0) -> Path:
    return _save(best_per_cost_figure(result, condition_index), path)


_BOX_HALF_M = 0.2  # half side of a single-point subject's box in the top view
_STRIP_HALF_M = 0.15  # half width of a two-point subject's strip (stretcher, equipment rack)
_LABEL_GAP_M = 0.28  # point labels this far outboard of their point: clear of every subject drawn on it


def _draw_cabin(ax, st, layout=None, values=None, title="", cmap=None, vmax=None):
    """Top view of the cabin in body axes (REP 103): horizontal = y with +y
    (left) on the left, vertical = x forward. Point labels sit outboard of
    their point, so no subject drawn on a point hides its label. Returns the
    scatter of ``values`` (None without)."""
    import matplotlib.patches as mpatches
    import matplotlib.transforms as mtrans
    from matplotlib.colors import to_rgb

    cab = st.cabin
    pts = {p.label: _xy(p.position) for p in cab.points}
    us = [v[0] for v in pts.values()]
    vs = [v[1] for v in pts.values()]
    sc = None
    if values is None:
        ax.scatter(us, vs, s=30, c="0.6", zorder=2)
    else:
        import matplotlib

        sc = ax.scatter(us, vs, s=520, c=[values[p] for p in pts], cmap=cmap, vmin=0.0, vmax=vmax,
                        zorder=2, edgecolors="k")
        cm = matplotlib.colormaps[cmap] if isinstance(cmap, str) else cmap
        for lab, (u, v) in pts.items():
            bg = cm(values[lab] / vmax if vmax else 0.0)
            t = ax.annotate(f"{values[lab]:.2f}", (u, v), ha="center", va="center", fontsize=7.5, zorder=3,
                            color=text_colour_on(bg))
            t.set_gid(f"value:{lab}")
    u_mid = (max(us) + min(us)) / 2
    for lab, (u, v) in pts.items():
        # outboard: +y points to the left of the plot (inverted axis), -y to the right
        out = 1.0 if u >= u_mid else -1.0
        t = ax.annotate(lab, (u + out * _LABEL_GAP_M, v), ha="right" if out > 0 else "left", va="center",
                        fontsize=8, color="0.25")
        t.set_gid(f"point:{lab}")
    if layout is not None:
        for sid, points in layout.placements:
            spec = cab.subject(sid)
            col = _ROLE_COLORS.get(spec.role, "0.4")
            tc = text_colour_on(to_rgb(col))
            if len(points) == 1:
                u, v = pts[points[0]]
                h = _BOX_HALF_M
                patch = mpatches.FancyBboxPatch((u - h, v - h), 2 * h, 2 * h, boxstyle="round,pad=0.02", fc=col,
                                                ec="k", alpha=0.9, zorder=3)
                patch.set_gid(f"subject:{sid}")
                ax.add_patch(patch)
                ax.annotate(sid, (u, v), ha="center", va="center", fontsize=7.5, color=tc, zorder=4)
            else:
                (u1, v1), (u2, v2) = pts[points[0]], pts[points[1]]
                ang = np.degrees(np.arctan2(v2 - v1, u2 - u1))
                length = float(np.hypot(u2 - u1, v2 - v1))
                w = 2 * _STRIP_HALF_M
                patch = mpatches.Rectangle((0, -w / 2), length, w, fc=col, ec="k", alpha=0.85, zorder=3)
                patch.set_transform(mtrans.Affine2D().rotate_deg(ang).translate(u1, v1) + ax.transData)
                patch.set_gid(f"subject:{sid}")
                ax.add_patch(patch)
                # text angle on the page: the horizontal axis is inverted, so mirror du
                page = np.degrees(np.arctan2(v2 - v1, -(u2 - u1)))
                rot = page if -90 < page <= 90 else page - 180
                ax.annotate(sid, ((u1 + u2) / 2, (v1 + v2) / 2), ha="center", va="center", fontsize=7.5,
                            color=tc, zorder=4, rotation=rot)
                if spec.ends:
                    # the named end inside the strip, next to its point: never under another artist or clipped
                    ax.plot([u1], [v1], "o", ms=7, mfc="w", mec="k", zorder=4)
                    f = min(0.3, 0.3 * length) / length
                    t = ax.annotate(spec.ends[0], (u1 + f * (u2 - u1), v1 + f * (v2 - v1)), ha="center",
                                    va="center", fontsize=7, color=tc, zorder=4, rotation=rot)
                    t.set_gid(f"end:{sid}:{spec.ends[0]}")
    ax.set_aspect("equal")
    pad = 0.75
    ax.set_xlim(max(us) + pad, min(us) - pad)  # inverted: +y (left) on the left, REP 103
    ax.set_ylim(min(vs) - 0.45, max(vs) + 0.45)
    ax.set_xlabel("y (m), +y = left (REP 103 body axes)", fontsize=8)
    ax.set_ylabel("x forward (m)", fontsize=8)
    ax.set_title(title, fontsize=9)
    return sc


def cabin_best_figure(result: StudyResult, cost_index: int = 0, condition_index: int = 0):
    """Top view per plant of the best layout for one cost and condition (Figure)."""
    st = result.study
    cost = st.costs[cost_index]
    cond = st.conditions[condition_index]
    n_p = len(st.plants)
    fig = _figure(figsize=(4.4 * n_p, 6.4))
    axes = np.atleast_1d(fig.subplots(1, n_p, squeeze=False)[0])
    for p, plant in enumerate(st.plants):
        r = result.ranking(plant.plant_id, cond.condition_id, cost.cost_id)
        lay = st.layouts.layout(r.best)
        _draw_cabin(axes[p], st, layout=lay,
                    title=f"{plant.label or plant.plant_id}: best {lay.layout_id}\n"
                          f"cost '{cost.cost_id}', VI/VI0 = {r.vi_norm[r.best]:.3f}")
    fig.suptitle("Cabin top view (nose up, left side on the left): best layout", fontsize=10)
    return fig


def plot_cabin_best(result: StudyResult, path: str | Path, cost_index: int = 0, condition_index: int = 0) -> Path:
    return _save(cabin_best_figure(result, cost_index, condition_index), path)


def floor_map_figure(result: StudyResult, condition_index: int = 0, harmonic: int = 0):
    """Top view per plant of |a| of the floor at every attachment point with no
    cabin subject, one harmonic (Figure); value labels in black or white,
    whichever contrasts more with their marker."""
    st = result.study
    cond = st.conditions[condition_index]
    n_p = len(st.plants)
    labels = st.cabin.labels
    maps = []
    for plant in st.plants:
        acc = result.free_floor_acc[(plant.plant_id, cond.condition_id)][harmonic]
        maps.append({lab: float(abs(acc[i])) for i, lab in enumerate(labels)})
    vmax = max(max(m.values()) for m in maps)
    fig = _figure(figsize=(4.4 * n_p + 1.2, 6.4))
    axes = fig.subplots(1, n_p, squeeze=False)[0]
    sc = None
    f = cond.freqs_hz[harmonic]
    for p, plant in enumerate(st.plants):
        sc = _draw_cabin(axes[p], st, values=maps[p], cmap="viridis", vmax=vmax,
                         title=f"{plant.label or plant.plant_id}\n|a_{st.cabin.axis}| at {f:g} Hz, no cabin subjects")
    fig.colorbar(sc, ax=list(axes), shrink=0.8, label="amplitude (m/s²)")
    fig.suptitle(f"Floor acceleration at the attachment points - condition '{cond.condition_id}'", fontsize=10)
    return fig


def plot_floor_map(result: StudyResult, path: str | Path, condition_index: int = 0, harmonic: int = 0) -> Path:
    return _save(floor_map_figure(result, condition_index, harmonic), path)


def write_figures(result: StudyResult, out_dir: str | Path) -> dict[str, Path]:
    """All four figures into ``out_dir`` (created); returns name -> path."""
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    return {
        "vi_per_layout": plot_vi_per_layout(result, d / FIGURE_FILES["vi_per_layout"]),
        "best_per_cost": plot_best_per_cost(result, d / FIGURE_FILES["best_per_cost"]),
        "cabin_best": plot_cabin_best(result, d / FIGURE_FILES["cabin_best"]),
        "floor_map": plot_floor_map(result, d / FIGURE_FILES["floor_map"]),
    }
