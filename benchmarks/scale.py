"""Scale: LIGGGHTS time per step against the co-driver's per-chunk work, 500 to 40,000 grains.

For each size, two co-driven runs of the same cell: no chemistry, and calcite dissolution
(stress law, K = 16). The cells are consolidated quickly and loosely (timing only: generated
denser at e = 0.3 so that the walls travel less, loose tolerance), then sheared for a few
chunks. Per chunk we read from results.h5:
wall time (LIGGGHTS run + snapshot write + commands + co-driver work), and for dissolution the
co-driver's own parse time (read, name, match the contact snapshot) and kinetics time (rates,
classes, commands). The engine-side cost of the chemistry (write_dump, re-typing, re-issued
matrices, full-run set-up) is the chunk wall time of the dissolution run minus the plain one
minus the co-driver's own time.

    python benchmarks/scale.py [--sizes 500 2500 10000 40000] [--chunks 4] [--chunk-steps 1000]

Writes benchmarks/results/scale.csv, scale.md and scale.png.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import sys
from pathlib import Path

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from liggchem.hpc.batch import Task, run_many  # noqa: E402
from tables import markdown_rows, merge_sizes  # noqa: E402
from liggchem.scene import derive, load  # noqa: E402

HERE = Path(__file__).resolve().parent
# the default wall speed (loop gain 0.061 per step): the 1-2 m/s used before locked the walls near
# 2x sigma0 at 10,000 and 40,000 grains (RESULTS.md section 8), and the scene check now refuses them
FAST_CONSOLIDATION = ["cell.void_ratio=0.3", "consolidation.tolerance=0.05",
                      "consolidation.rest_ratio=0.01", "consolidation.max_steps=200000",
                      "consolidation.check_every=2000"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[500, 2500, 10000, 40000])
    ap.add_argument("--chunks", type=int, default=4)
    ap.add_argument("--chunk-steps", type=int, default=1000)
    ap.add_argument("--work", type=Path, default=HERE / "scratch" / "scale")
    ap.add_argument("--results", type=Path, default=HERE / "results")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                    help="override a scene value after the fast consolidation settings (repeatable)")
    ap.add_argument("--replace", action="store_true",
                    help="drop the sizes already in results/scale.csv instead of keeping them")
    args = ap.parse_args()
    rows = []
    for n in args.sizes:
        base = load("paper_biaxial", [f"cell.n_grains={n}"])
        steps = args.chunks * args.chunk_steps
        strain = steps * derive(base).strain_rate * derive(base).timestep * (1 - 1e-9)
        common = [f"cell.n_grains={n}", f"shear.axial_strain_end={strain:.10g}",
                  f"shear.chunk_steps={args.chunk_steps}", "output.plots=false", "numerics.n_classes=16",
                  *FAST_CONSOLIDATION, *args.overrides]
        tasks = [Task(f"{n} grains, no chemistry", "paper_biaxial", args.work / f"n{n}-none", tuple(common)),
                 Task(f"{n} grains, calcite", "dissolution_calcite_stress", args.work / f"n{n}-calcite",
                      tuple(common))]
        run_many(tasks, jobs=1)  # one at a time: timings undisturbed by each other
        with h5py.File(tasks[0].run_dir / "results.h5") as f:
            plain = f["chunks/wall_s"][()]
        with h5py.File(tasks[1].run_dir / "results.h5") as f:
            wall = f["chunks/wall_s"][()]
            d = f["chemistry/diagnostics"]
            parse, advance, contacts = d["parse_s"][()], d["advance_s"][()], d["n_contacts"][()]
        k = min(len(plain), len(wall))
        sl = slice(1, k)  # the first chunk carries the stage-2 set-up in both runs
        engine_chem = wall[sl] - plain[sl] - parse[sl] - advance[sl]
        rows.append({
            "grains": n, "contacts": int(np.median(contacts)), "chunk_steps": args.chunk_steps,
            "liggghts_s_per_step": float(np.median(plain[sl]) / args.chunk_steps),
            "chunk_wall_plain_s": float(np.median(plain[sl])), "chunk_wall_calcite_s": float(np.median(wall[sl])),
            "parse_s": float(np.median(parse[sl])), "kinetics_map_s": float(np.median(advance[sl])),
            "engine_chemistry_s": float(np.median(engine_chem)),
            "codriver_fraction": float(np.median((parse[sl] + advance[sl]) / wall[sl])),
            "chemistry_overhead_ratio": float(np.median(wall[sl]) / np.median(plain[sl])),
        })
        print(rows[-1], flush=True)
    table = pd.DataFrame(rows)
    args.results.mkdir(parents=True, exist_ok=True)
    if not args.replace:  # sizes measured earlier stay unless re-measured now
        table = merge_sizes(table, args.results / "scale.csv", {"chunk_steps": args.chunk_steps})
    table.to_csv(args.results / "scale.csv", index=False)

    fig, ax = plt.subplots(figsize=(6, 4.2), dpi=120)
    ax.loglog(table["contacts"], table["chunk_wall_plain_s"], "o-", label="LIGGGHTS chunk (no chemistry)")
    ax.loglog(table["contacts"], table["parse_s"], "s-", label="co-driver: parse snapshot")
    ax.loglog(table["contacts"], table["kinetics_map_s"], "^-", label="co-driver: kinetics + class map")
    ax.loglog(table["contacts"], table["engine_chemistry_s"].clip(lower=1e-4), "v-",
              label="engine side of chemistry (dump, re-type, set-up)")
    ax.set_xlabel("contacts")
    ax.set_ylabel(f"seconds per chunk of {args.chunk_steps} steps")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(args.results / "scale.png")

    cols = list(table.columns)
    lines = [f"# Scale, measured {dt.date.today()}", "",
             f"Machine: {platform.machine()}, {os.cpu_count()} cores; serial LIGGGHTS; runs one at a time. "
             f"Command: `python benchmarks/scale.py --sizes {' '.join(map(str, args.sizes))} --chunks {args.chunks} "
             f"--chunk-steps {args.chunk_steps}" + "".join(f" --set {o}" for o in args.overrides)
             + "` (sizes already in scale.csv are kept; they may have had other --set values). "
             f"Medians over chunks 2..{args.chunks}.", "",
             *markdown_rows(table, cols, digits=4)]
    lines += ["", "![scale](scale.png)", ""]
    (args.results / "scale.md").write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
