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
           "FIGURE_FILES"]

FIGURE_FILES = {
    "vi_per_layout": "vi_per_layout.png",
    "best_per_cost": "best_per_cost.png",
    "cabin_best": "cabin_best.png",
    "floor_map": "floor_map.png",
}

_ROLE_COLORS = {"pilot": "#4c72b0", "crew": "#55a868", "patient": "#c44e52", "equipment": "#8172b2"}


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _xy(pos) -> tuple[float, float]:
    """Top view: nose up (x up the page), left side on the left (+y to the left)."""
    return -float(pos[1]), float(pos[0])


def plot_vi_per_layout(result: StudyResult, path: str | Path, cost_index: int = 0, condition_index: int = 0) -> Path:
    plt = _plt()
    st = result.study
    cost = st.costs[cost_index]
    cond = st.conditions[condition_index]
    L = len(st.layouts)
    ids = [st.layouts.layout_id(i) for i in range(L)]
    x = np.arange(L)
    n_p = len(st.plants)
    width = 0.8 / n_p
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(max(7.0, 0.6 * L + 3), 7.5), sharex=True,
                                  gridspec_kw={"height_ratios": [3, 2]})
    for p, plant in enumerate(st.plants):
        r = result.ranking(plant.plant_id, cond.condition_id, cost.cost_id)
        bars = ax.bar(x + (p - (n_p - 1) / 2) * width, r.vi_norm, width, label=plant.label or plant.plant_id)
        ax.bar_label(bars, fmt="%.2f", fontsize=7, padding=1)
        bars[r.best].set_edgecolor("k")
        bars[r.best].set_linewidth(1.5)
        bars[r.best].set_hatch("//")
    ax.axhline(1.0, color="0.5", lw=0.8, ls="--")
    ax.set_ylabel(f"VI / VI(nominal {st.layouts.layout_id(st.baseline)})")
    ax.set_title(f"Vibration index per layout — cost '{cost.cost_id}' ({cost.label}), condition '{cond.condition_id}'"
                 "\nhatched: best layout per plant", fontsize=10)
    ax.legend(fontsize=8)
    markers = ["o", "s", "^", "D", "v", "P", "X", "*"]
    subs = st.cabin.subjects
    for p, plant in enumerate(st.plants):
        y = result.aw_primary(p, condition_index)
        for j, s in enumerate(subs):
            ax2.plot(x, y[:, j], marker=markers[j % len(markers)], ls="-" if p == 0 else ":",
                     color=f"C{j}", label=s.subject_id if p == 0 else None, ms=4)
    ax2.set_ylabel("a_w (m/s²)")
    ax2.set_xticks(x, ids)
    ax2.set_xlabel("layout  (solid: " + st.plants[0].plant_id +
                   (", dotted: " + ", ".join(p.plant_id for p in st.plants[1:]) if n_p > 1 else "") + ")")
    ax2.legend(fontsize=7, ncol=min(6, len(subs)))
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_best_per_cost(result: StudyResult, path: str | Path, condition_index: int = 0) -> Path:
    plt = _plt()
    st = result.study
    cond = st.conditions[condition_index]
    n_p = len(st.plants)
    n_c = len(st.costs)
    fig, ax = plt.subplots(figsize=(max(7.0, 1.6 * n_c + 3), 4.8))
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
    ax.legend(fontsize=8)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _draw_cabin(ax, st, layout=None, values=None, title="", cmap=None, vmax=None):
    import matplotlib.patches as mpatches

    cab = st.cabin
    pts = {p.label: _xy(p.position) for p in cab.points}
    xs = [v[0] for v in pts.values()]
    ys = [v[1] for v in pts.values()]
    if values is None:
        ax.scatter(xs, ys, s=30, c="0.6", zorder=2)
    else:
        sc = ax.scatter(xs, ys, s=380, c=[values[p] for p in pts], cmap=cmap, vmin=0.0, vmax=vmax,
                        zorder=2, edgecolors="k")
        for lab, (u, v) in pts.items():
            ax.annotate(f"{values[lab]:.2f}", (u, v), ha="center", va="center", fontsize=7, zorder=3,
                        color="w" if values[lab] > 0.6 * (vmax or 1) else "k")
    for lab, (u, v) in pts.items():
        ax.annotate(lab, (u, v), xytext=(0, -17 if values is not None else -12), textcoords="offset points",
                    ha="center", fontsize=7, color="0.3")
    if layout is not None:
        for sid, points in layout.placements:
            spec = cab.subject(sid)
            col = _ROLE_COLORS.get(spec.role, "0.4")
            if len(points) == 1:
                u, v = pts[points[0]]
                ax.add_patch(mpatches.FancyBboxPatch((u - 0.17, v - 0.17), 0.34, 0.34,
                                                     boxstyle="round,pad=0.02", fc=col, ec="k", alpha=0.85, zorder=3))
                ax.annotate(sid, (u, v), ha="center", va="center", fontsize=6.5, color="w", zorder=4)
            else:
                (u1, v1), (u2, v2) = pts[points[0]], pts[points[1]]
                ang = np.degrees(np.arctan2(v2 - v1, u2 - u1))
                length = float(np.hypot(u2 - u1, v2 - v1))
                w = 0.3
                t = mpatches.Rectangle((0, -w / 2), length, w, fc=col, ec="k", alpha=0.75, zorder=3)
                import matplotlib.transforms as mtrans

                t.set_transform(mtrans.Affine2D().rotate_deg(ang).translate(u1, v1) + ax.transData)
                ax.add_patch(t)
                rot = ang if -90 < ang <= 90 else ang - 180
                ax.annotate(sid, ((u1 + u2) / 2, (v1 + v2) / 2), ha="center", va="center", fontsize=6.5,
                            color="w", zorder=4, rotation=rot)
                if spec.ends:
                    ax.plot([u1], [v1], "o", ms=9, mfc="w", mec="k", zorder=4)
                    ax.annotate(spec.ends[0], (u1, v1), xytext=(0, 8), textcoords="offset points",
                                ha="center", fontsize=6)
    ax.set_aspect("equal")
    pad = 0.6
    ax.set_xlim(min(xs) - pad, max(xs) + pad)
    ax.set_ylim(min(ys) - pad, max(ys) + pad)
    ax.set_xlabel("← left (+y)   lateral (m)   right →", fontsize=8)
    ax.set_ylabel("x forward (m)", fontsize=8)
    ax.set_title(title, fontsize=9)
    return None if values is None else sc


def plot_cabin_best(result: StudyResult, path: str | Path, cost_index: int = 0, condition_index: int = 0) -> Path:
    plt = _plt()
    st = result.study
    cost = st.costs[cost_index]
    cond = st.conditions[condition_index]
    n_p = len(st.plants)
    fig, axes = plt.subplots(1, n_p, figsize=(4.2 * n_p, 6.2), squeeze=False, layout="constrained")
    for p, plant in enumerate(st.plants):
        r = result.ranking(plant.plant_id, cond.condition_id, cost.cost_id)
        lay = st.layouts.layout(r.best)
        _draw_cabin(axes[0, p], st, layout=lay,
                    title=f"{plant.label or plant.plant_id}: best {lay.layout_id}\n"
                          f"cost '{cost.cost_id}', VI/VI0 = {r.vi_norm[r.best]:.3f}")
    fig.suptitle("Cabin top view (nose up): best layout", fontsize=10)
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_floor_map(result: StudyResult, path: str | Path, condition_index: int = 0, harmonic: int = 0) -> Path:
    plt = _plt()
    st = result.study
    cond = st.conditions[condition_index]
    n_p = len(st.plants)
    labels = st.cabin.labels
    maps = []
    for plant in st.plants:
        acc = result.free_floor_acc[(plant.plant_id, cond.condition_id)][harmonic]
        maps.append({lab: float(abs(acc[i])) for i, lab in enumerate(labels)})
    vmax = max(max(m.values()) for m in maps)
    fig, axes = plt.subplots(1, n_p, figsize=(4.2 * n_p + 1.2, 6.2), squeeze=False, layout="constrained")
    sc = None
    f = cond.freqs_hz[harmonic]
    for p, plant in enumerate(st.plants):
        sc = _draw_cabin(axes[0, p], st, values=maps[p], cmap="viridis", vmax=vmax,
                         title=f"{plant.label or plant.plant_id}\n|a_{st.cabin.axis}| at {f:g} Hz, no cabin subjects")
    fig.colorbar(sc, ax=axes[0, :].tolist(), shrink=0.8, label="amplitude (m/s²)")
    fig.suptitle(f"Floor acceleration at the attachment points — condition '{cond.condition_id}'", fontsize=10)
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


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
