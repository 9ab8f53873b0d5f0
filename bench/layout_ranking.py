"""Layout-ranking throughput: the batched fast path vs re-assembling the closed loop per layout.

A generated large cabin (10 rows x 4 sides = 40 attachment points; two fixed
pilots, two patients on lateral stretchers, two pieces of equipment, four crew:
14 occupied vertical DOFs per layout; 508,048 feasible layouts) with the
project's real subject models on a generated 12-mode reciprocal modal floor
(hems_vibration.layouts.synthetic; the demo helicopter has only 10 points).

Measured in one process, on one core (BLAS threads pinned to 1):
- enumeration of every feasible layout from the rules (timed separately);
- the fast path: all layouts, Nb/rev, nominal loads -> a_w of every rating
  point (compliance and subject tables computed once, timed separately), and
  the same without its two-level elimination;
- the baseline: for a sample of the same layouts, couple the vehicle with the
  layout's elements (closed-loop state space, hems_vibration.coupling.couple)
  and compute its frequency response (balanced LU at the harmonic, the faster
  and accurate choice for one frequency) and ratings; its numbers are checked
  against the fast path;
- how the fast path's cost grows with the number of occupied DOFs.

Last line: key=value pairs (layouts_per_s, speedup_vs_reassembly, ...).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hems_vibration.iso2631 import harmonic_aw  # noqa: E402
from hems_vibration.layouts import evaluate as ev  # noqa: E402
from hems_vibration.layouts.cabin import load_cabin  # noqa: E402
from hems_vibration.layouts.cost import table6_costs, vibration_index  # noqa: E402
from hems_vibration.layouts.elements import default_builder  # noqa: E402
from hems_vibration.layouts.enumerate import enumerate_layouts  # noqa: E402
from hems_vibration.layouts.synthetic import generated_cabin, modal_floor  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline-sample", type=int, default=24, help="layouts evaluated by re-assembly")
    ap.add_argument("--rows", type=int, default=10)
    args = ap.parse_args()

    subj = ROOT / "config" / "subjects"
    models = {"pilot": subj / "seated.yaml", "crew": subj / "seated.yaml",
              "patient": subj / "patient.yaml", "equipment": subj / "equipment.yaml"}
    with tempfile.TemporaryDirectory() as tmp:
        path = generated_cabin(Path(tmp) / "large_cabin.yaml", {k: str(v) for k, v in models.items()},
                               n_rows=args.rows, sides=("A", "B", "C", "D"), crew_pairs=0)
        cabin = load_cabin(path)
    t = time.perf_counter()
    layouts = enumerate_layouts(cabin)
    t_enum = time.perf_counter() - t
    L = len(layouts)
    n_dofs = sum(s.mount.n_points for s in cabin.subjects)
    print(f"cabin: {len(cabin.points)} attachment points, {len(cabin.subjects)} subjects, "
          f"{n_dofs} occupied vertical DOFs, {len(cabin.rules)} rules")
    print(f"enumeration: {L} feasible layouts in {t_enum:.3f} s ({L / t_enum:,.0f} layouts/s)")

    G = modal_floor({p.label: p.position for p in cabin.points}, n_modes=12, seed=1)
    exc = ev.Excitation("cruise", np.array([25.0]), ("hub.fx", "hub.fy", "hub.fz"),
                        np.array([[0.036, 0.014, 0.164]]) * 6500 * 9.80665)
    plant = ev.Plant("nominal", G)
    t = time.perf_counter()
    comp = ev.plant_compliance(plant, [cabin.dof(p) for p in cabin.labels], exc)
    tables = ev.subject_tables(layouts, exc.freqs_hz, default_builder)
    t_setup = time.perf_counter() - t
    n_cand = sum(len(np.unique(layouts.choice[:, s])) for s in range(len(cabin.subjects)))
    print(f"set-up (plant compliance + {n_cand} subject placements, once per plant): {t_setup:.2f} s")

    # ---- fast path: every layout
    chunk = 16384
    t = time.perf_counter()
    aw = np.concatenate([ev.evaluate_choice(comp, tables, layouts.choice[i : i + chunk])
                         for i in range(0, L, chunk)], axis=1)[0]
    starts = np.cumsum([0] + [len(tb.columns) for tb in tables])[:-1]
    y = aw[:, [s + tb.primary for s, tb in zip(starts, tables)]]
    cost = table6_costs(cabin.subject_ids, [s.role for s in cabin.subjects], ["equal"])[0]
    vi = vibration_index(y, cost.W)
    best = int(np.argmin(vi))
    t_fast = time.perf_counter() - t
    rate = L / t_fast
    print(f"fast path: {L} layouts in {t_fast:.2f} s = {rate:,.0f} layouts/s "
          f"(a_w of {aw.shape[1]} rating points + VI; best {layouts.layout_id(best)})")
    # the same without the two-level elimination (every layout solves all its varying DOFs)
    sub = layouts.choice[:100_000]
    t = time.perf_counter()
    for i in range(0, len(sub), ev.BLOCK_LAYOUTS):
        ev._evaluate_block(comp, tables, sub[i : i + ev.BLOCK_LAYOUTS], [0, 1])
    one_level = len(sub) / (time.perf_counter() - t)
    print(f"  single-level (pilots condensed, 12 DOFs solved per layout): {one_level:,.0f} layouts/s")

    # ---- baseline: closed-loop re-assembly for a sample of the same layouts
    rng = np.random.default_rng(0)
    sample = rng.choice(L, size=min(args.baseline_sample, L), replace=False)
    elements = {int(i): ev.layout_elements(cabin, layouts.layout(int(i)), default_builder) for i in sample}
    from hems_vibration.coupling import couple

    t = time.perf_counter()
    ref = []
    for i in sample:
        els = elements[int(i)]
        cl = couple(G, els, with_rating=True)
        names = [f"{e.element_id}/{o}" for e in els for o in e.rating.outputs]
        # balanced LU per frequency with refinement: for one harmonic this is both
        # faster and (with the stiff stretcher states) more accurate than the
        # model's eigendecomposition-based freqresp
        H = cl.select(outputs=names, inputs=list(exc.inputs)).freqresp(exc.freqs_hz, method="dense")
        r = np.einsum("hij,hj->hi", H, exc.amplitudes[0])
        cols = [c for e in els for c in e.rating_spec]
        ref.append([float(harmonic_aw(exc.freqs_hz, r[:, j], c.weighting, c.k)) for j, c in enumerate(cols)])
    t_base = time.perf_counter() - t
    base_rate = len(sample) / t_base
    err = float(np.max(np.abs(np.array(ref) / aw[sample] - 1)))
    print(f"re-assembly baseline: {len(sample)} layouts in {t_base:.2f} s = {base_rate:,.1f} layouts/s "
          f"(couple + closed-loop frequency response; closed loop ~{cl.n_states} states); "
          f"max relative difference to the fast path {err:.1e}")
    speedup = rate / base_rate

    # ---- cost vs occupied DOFs: the same layouts with subsets of the subjects
    print("cost vs occupied DOFs (first 50,000 layouts, subsets of the subjects; 'varying' excludes the fixed pilots):")
    sub = layouts.choice[:50_000]
    groups = [("pilots", ["pilot"]), ("+patients", ["pilot", "patient"]),
              ("+equipment", ["pilot", "patient", "equipment"]), ("+crew", ["pilot", "patient", "equipment", "crew"])]
    growth = []
    for label, roles in groups:
        cols = [s for s, spec in enumerate(cabin.subjects) if spec.role in roles]
        nd = sum(tables[s].n_dofs for s in cols)
        varying = sum(tables[s].n_dofs for s in cols if cabin.subjects[s].role != "pilot")
        tb = [tables[s] for s in cols]
        t = time.perf_counter()
        for i in range(0, len(sub), chunk):
            ev.evaluate_choice(comp, tb, sub[i : i + chunk][:, cols])
        dt = time.perf_counter() - t
        growth.append((nd, varying, len(sub) / dt))
        print(f"  {label:<11} {nd:>2} occupied DOFs ({varying:>2} varying): {len(sub) / dt:>12,.0f} layouts/s "
              f"({1e6 * dt / len(sub):6.2f} us/layout)")

    print(
        f"n_layouts={L} n_points={len(cabin.points)} n_dofs={n_dofs} enumeration_s={t_enum:.3f} "
        f"setup_s={t_setup:.2f} layouts_per_s={rate:.0f} single_level_layouts_per_s={one_level:.0f} "
        f"baseline_layouts_per_s={base_rate:.2f} "
        f"speedup_vs_reassembly={speedup:.0f} max_rel_diff={err:.1e} "
        + " ".join(f"layouts_per_s_{nd}dof={r:.0f}" for nd, _, r in growth)
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
