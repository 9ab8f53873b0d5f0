"""``hems-vibration import-model``: NASTRAN SOL 103 OP2 (+ BDF) -> the project's modal ROM (.npz + YAML)."""

from __future__ import annotations

import argparse

HELP = ("import a NASTRAN SOL 103 normal-modes OP2 (with its BDF for grid coordinates and output frames) "
        "as the project's state-space model: DOFs named by a points map, modal damping from it, "
        "force inputs and disp/vel/acc outputs at the named points (see docs/nastran.md)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", metavar="FILE.op2", help="the NASTRAN OP2 of a SOL 103 (normal modes) run")
    parser.add_argument("--points", required=True, metavar="MAP.yaml",
                        help="points map: point name -> grid (and axes), units, damping, rigid-body modes, checks")
    parser.add_argument("--bdf", metavar="FILE.bdf",
                        help="the model's bulk data (GRID, CORDi): grid coordinates and output frames "
                             "(default: the map's 'bdf', else eigenvectors are taken as in the basic frame)")
    parser.add_argument("--subcase", type=int, help="subcase of the eigenvectors (default: the only one)")
    parser.add_argument("--name", help="model name (default: the map's 'name', else the OP2's stem)")
    parser.add_argument("-o", "--output", required=True, metavar="MODEL.npz",
                        help="the model to write: MODEL.npz (A, B, C, D) and its sidecar MODEL.yaml; "
                             "the directory must exist")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from hems_vibration.commands.outputs import atomic_files_in, check_outputs
    from hems_vibration.errors import InputError

    out = Path(args.output)
    if out.suffix != ".npz":
        raise InputError(f"-o {out}: the model file must end in .npz (its sidecar is {out.stem}.yaml)")
    check_outputs({"FILE": args.input, "--bdf": args.bdf, "--points": args.points},
                  {"-o": [out, out.with_suffix(".yaml")]})
    if not out.parent.is_dir():
        raise InputError(f"-o {out}: directory {out.parent} does not exist (create it first)")
    from hems_vibration.vehicle.model_files import save_model
    from hems_vibration.vehicle.nastran import import_op2

    imp = import_op2(args.input, args.points, bdf=args.bdf, subcase=args.subcase, name=args.name)
    with atomic_files_in(out.parent, "-o", create=False) as stage:
        save_model(stage / out.name, imp.model, provenance=dict(imp.provenance), overwrite=True)
    m, meta = imp.modes, imp.provenance
    f = m.frequencies_hz
    print(f"wrote {out} and {out.with_suffix('.yaml').name}: {imp.model.n_states} states, "
          f"{len(imp.model.inputs)} inputs, {len(imp.model.outputs)} outputs; {f.size} modes "
          f"{f.min():.4g} .. {f.max():.4g} Hz ({meta.get('rigid_modes', 0)} rigid-body) from subcase "
          f"{meta.get('subcase')} of {args.input}")
    print(f"points: {', '.join(f'{k}=grid {v}' for k, v in meta['grids'].items())}")
    if "rigid_body_mass_kg" in meta:
        cg = ", ".join(f"{x:.4g}" for x in meta["rigid_body_cg_m"])
        print(f"rigid-body modes carry {meta['rigid_body_mass_kg']:.6g} kg, centre of gravity ({cg}) m")
    for n in imp.notes:
        print(f"note: {n}")
    return 0
