"""Co-driver overhead: the same scene as (a) the rendered deck run by hand in plain LIGGGHTS,
(b) co-driven without chemistry, (c) co-driven with calcite dissolution at default settings,
(d) co-driven MICP on the same cell (the scene of (b) with chemistry.model = "micp" and the MICP
scenes' treatment, 3.5 days, and coupling). Whole-process wall times, the variants
interleaved a b c d a b c d ... so that drift of the machine hits all alike; ratios are taken
within each repetition and reported as median and min-max.

    python benchmarks/overhead.py [--repeat 3] [--set section.key=value ...] [--stage1-cache DIR]

With ``--stage1-cache`` the co-driven variants start their shear from one stored consolidation (how
sweeps and the paper sets run: the shear is all the user pays for), filled by a warm-up run of each
that is not measured; the table then also gives each run's shear stage alone (the sum of /chunks
wall_s, and the CPU time of the whole child process, user + sys) and the shear-stage ratios, where
stage 1 no longer hides the chemistry's cost. (a) is left out then (a hand deck has no store).

Writes benchmarks/results/overhead.md and overhead.csv.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from liggchem.testtypes import deck as build
from liggchem.resources import builtin_scene_names
from liggchem.scene import load

HERE = Path(__file__).resolve().parent
MICP = ('chemistry.model="micp"', "micp.t_treat=3e5", "micp.chemical_duration=1e5",
        "shear.coupling='adaptive'", "shear.adaptive_tolerance=0.05", "micp.release_steps=500")
VARIANTS = {  # name -> (scene, overrides of the variant)
    "a_hand": ("paper_biaxial", ()),
    "b_codriven_none": ("paper_biaxial", ()),
    "c_codriven_calcite": ("dissolution_calcite_stress", ()),
    "d_codriven_micp": ("paper_biaxial", MICP),
}


def run_variant(name: str, scene: str, overrides: list[str], work: Path, cache: Path | None = None) -> dict:
    """Wall time of one run; co-driven with a store: also its shear stage's wall (/chunks) and its CPU."""
    out = work / f"{name}-{time.monotonic_ns()}"
    if name == "a_hand":
        build(load(scene, overrides)).write(out)
        t0 = time.monotonic()
        subprocess.run(["liggghts", "-in", "in.liggchem", "-log", "log.liggghts"], cwd=out, check=True,
                       stdout=subprocess.DEVNULL)
        return {"wall_s": time.monotonic() - t0}
    cmd = [sys.executable, "-m", "liggchem", "run", scene, "--out", str(out), "--quiet"]
    if cache is not None:
        cmd += ["--stage1-cache", str(cache)]
    for o in overrides:
        cmd += ["--set", o]
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.monotonic() - t0
    if os.waitstatus_to_exitcode(status):
        raise RuntimeError(f"{' '.join(cmd)} failed")
    row = {"wall_s": wall, "cpu_s": usage.ru_utime + usage.ru_stime}
    if cache is not None:
        import h5py

        with h5py.File(out / "results.h5", "r") as f:
            row["shear_wall_s"] = float(np.sum(f["chunks/wall_s"][()]))
    shutil.rmtree(out, ignore_errors=True)
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--results", type=Path, default=HERE / "results")
    ap.add_argument("--work", type=Path, default=HERE / "scratch" / "overhead")
    ap.add_argument("--stage1-cache", type=Path, default=None,
                    help="co-driven runs start from one stored consolidation; report the shear stage")
    args = ap.parse_args()
    overrides = args.overrides + ["output.plots=false"]
    variants = {k: v for k, v in VARIANTS.items() if v[0] in builtin_scene_names() and k in args.variants}
    cache = args.stage1_cache.absolute() if args.stage1_cache else None
    stem = "overhead_shear" if cache is not None else "overhead"
    if cache is not None:
        variants.pop("a_hand", None)
        for name, (scene, extra) in variants.items():  # fill the store (not measured)
            run_variant(name, scene, [*extra, *overrides, "shear.axial_strain_end=1e-4"], args.work, cache)
    rows = []
    for rep in range(args.repeat):
        for name, (scene, extra) in variants.items():
            row = run_variant(name, scene, [*extra, *overrides], args.work, cache)
            rows.append({"repeat": rep, "variant": name, "scene": scene, **row})
            print(f"repeat {rep} {name:22s} " + " ".join(f"{k} {v:7.2f}" for k, v in row.items()), flush=True)
    table = pd.DataFrame(rows)
    value = "shear_wall_s" if cache is not None else "wall_s"
    wide = table.pivot(index="repeat", columns="variant", values=value)
    ratios = {}
    if {"a_hand", "b_codriven_none"} <= set(wide):
        ratios["(b)/(a) co-driven no chemistry / hand"] = wide["b_codriven_none"] / wide["a_hand"]
    if {"b_codriven_none", "c_codriven_calcite"} <= set(wide):
        ratios["(c)/(b) calcite dissolution / no chemistry"] = wide["c_codriven_calcite"] / wide["b_codriven_none"]
    if {"b_codriven_none", "d_codriven_micp"} <= set(wide):
        ratios["(d)/(b) MICP / no chemistry"] = wide["d_codriven_micp"] / wide["b_codriven_none"]
    args.results.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.results / f"{stem}.csv", index=False)
    what = ("the shear stage alone (sum of /chunks wall_s), every co-driven run from one stored consolidation"
            if cache is not None else "whole-process wall times")
    lines = [f"# Co-driver overhead, measured {dt.date.today()}", "",
             f"Machine: {platform.machine()}, {os.cpu_count()} cores; serial LIGGGHTS; {args.repeat} repetitions, "
             f"variants interleaved; ratios of {what}.", "",
             f"Command: `python benchmarks/overhead.py --repeat {args.repeat} "
             + " ".join(f"--set {o}" for o in args.overrides)
             + (" --stage1-cache DIR" if cache is not None else "") + "`", "",
             "| variant | scene | median wall (s) | min-max (s) |"
             + (" median shear stage (s) | median CPU (s) |" if cache is not None else ""),
             "|---|---|---|---|" + ("---|---|" if cache is not None else "")]
    for name, g in table.groupby("variant"):
        w = g["wall_s"].to_numpy()
        extra = (f" {np.median(g['shear_wall_s']):.2f} | {np.median(g['cpu_s']):.2f} |" if cache is not None else "")
        lines.append(f"| {name} | {g['scene'].iloc[0]} | {np.median(w):.2f} | {w.min():.2f}-{w.max():.2f} |" + extra)
    lines += ["", "| ratio (per repetition) | median | min-max |", "|---|---|---|"]
    for label, r in ratios.items():
        lines.append(f"| {label} | {np.median(r):.3f} | {r.min():.3f}-{r.max():.3f} |")
    (args.results / f"{stem}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
