"""Stage 1 (isotropic consolidation): where its steps go, and what each way of shortening it does.

Renders the paper cell at 1 MPa (``paper_biaxial``) and the MICP cell at 100 kPa
(``micp_untreated_dense``, and for one row ``micp_untreated_loose``), then runs stage-1-only
variants of the rendered deck by hand (the real binary, one process per variant, two at a time)
and reads each variant's consolidation samples: steps to converge, porosity, mean coordination,
worst wall deviation and v_rms at the end, and the steps spent before the first wall reached
90 % of sigma0 (the approach) against after it (settling).

Variants (all on the same generated specimen unless said):
- ``current``: the deck as rendered (bang-bang-like P servo, kp 1, vel_max 0.5 m/s at 1 MPa and
  0.05 m/s at 100 kPa; converged when every wall is within 0.5 % and v_rms < 1e-4 sqrt(sigma0/rho),
  checked every 2000 steps).
- ``rest_1e-3``: rest when v_rms < 1e-3 sqrt(sigma0/rho), checked every 500 steps.
- ``dense_generation``: the generator places the grains at e = 0.27 instead of 0.54.
- ``viscous``: ``fix viscous`` (damping time 200 steps for the mean grain) through all of stage 1;
  ``viscous+rest_1e-3`` with the relaxed rest criterion too.
- ``gentle_servo``: once every wall is within 2 %, the servo's gain drops 30x (locally stable).
- ``gain_0.09+rest_1e-3``: all walls 1.48x faster (servo loop gain 0.09 per step instead of
  0.061, the most the scene check allows with margin), relaxed rest criterion.
- ``fast_platens``: platens at twice the lateral speed (equal strain rates in both directions).
- ``fast_approach``: 10x wall speed until any wall feels 5 % of sigma0 (100 kPa only).
- ``growth``: radius expansion with ``fix adapt ... atom diameter`` (the grains grow into a box
  sized for e = 0.21).
- ``combined`` (scene options: e = 0.27, rest 1e-3 checked every 500 steps) and
  ``combined+settle_N`` (and an integral term of N steps in the servo once every wall carries
  0.9 sigma0, by ``fix_modify ... servo/ctrlParam``): ``--only combined+settle_250 --no-current``.

Usage: python benchmarks/stage1.py [--quick] [--max-steps N]; writes results/stage1.md and .csv.

``--seeds``: the scene options that shorten stage 1, end to end (``liggchem.driver.run``, one run at
a time) on seeds 12345, 22345 and 32345 of both cells, stage 1 and the shear to ``--strain``
(default 5 %, past the peak): stage-1 steps, porosity, coordination, peak q, q and eps_v at the end,
against the current defaults on the same seeds, and the specimen's shape change while it settles.
Variants (scene overrides, ``SEED_VARIANTS``): ``current`` (the defaults), ``current_check1000``
(the defaults checked every 1000 steps instead of 2000: the same criterion, only the engine's runs
cut differently, a round-off perturbation that shows the chaotic spread of the prepared state on
one seed), ``combined`` (dense
generation e = 0.27, rest_ratio 1e-3 checked every 500 steps), ``rest_1e-3`` (the rest criterion
alone) and ``e0.40+rest_1e-3`` (generation at e = 0.40 and the rest criterion). Writes
results/stage1_seeds.md and .csv; the runs already in results/stage1_seeds.csv or in
results/stage1_seeds.partial.csv (an interrupted invocation) are not run again (move the csv aside to
measure anew). Usage (issue 30's table, about 70 min on 2 shared cores):

    python benchmarks/stage1.py --seeds --cells "1 MPa" --variants current current_check1000 combined \
        rest_1e-3 e0.40+rest_1e-3
    python benchmarks/stage1.py --seeds --cells "100 kPa" --variants current current_check1000 combined
"""

from __future__ import annotations

import argparse
import math
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from tables import markdown_rows  # noqa: E402

OUT = HERE / "results"
WALLS = ("left", "right", "bottom", "top")
COLUMNS = ["cell", "scene", "variant", "wall_s", "exit", "converged", "steps", "approach_steps", "porosity",
           "coordination", "worst_wall_dev", "v_rms", "note"]


def render(scene: str, out: Path, overrides: list[str]) -> Path:
    cmd = [sys.executable, "-m", "liggchem", "render", scene, str(out)]
    for o in overrides:
        cmd += ["--set", o]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return out


def _sample_line(cons: str) -> str:
    return next(line for line in cons.splitlines() if line.startswith("fix             sample"))


def _edit_consolidation(cons: str, rest: float | None = None, check: int | None = None,
                        max_checks: int | None = None) -> str:
    if rest is not None:
        cons = re.sub(r"\(v_vrms<[0-9.e+-]*\)", f"(v_vrms<{rest:.8g})", cons)
    if check is not None:
        cons = cons.replace("run             2000", f"run             {check}")
    if max_checks is not None:
        cons = re.sub(r"variable        check loop \d+", f"variable        check loop {max_checks}", cons)
    return cons


KINDS = ("current", "rest_1e-3", "gain_0.09+rest_1e-3", "dense_generation", "viscous", "viscous+rest_1e-3",
         "gentle_servo", "fast_approach", "growth", "fast_platens")
"""The stage-1-only variants made by editing the rendered deck (:func:`build`)."""


def build(kind: str, src: Path, dst: Path, sigma0: float, max_steps: int) -> Path:
    """Copy the rendered deck ``src`` to ``dst`` and write its stage-1-only variant ``in.s1``."""
    shutil.copytree(src, dst)
    setup = (dst / "in.setup").read_text()
    cons = (dst / "in.consolidate").read_text()
    rest0 = float(re.search(r"\(v_vrms<([0-9.e+-]*)\)", cons).group(1))
    vel = float(re.search(r"vel_max ([0-9.e+-]+)", setup).group(1))
    n = int((dst / "specimen.data").read_text().split("\n")[2].split()[0])
    check = int(re.search(r"^run\s+(\d+)", cons, re.M).group(1))
    pre: list[str] = []
    if kind == "rest_1e-3":
        cons, check = _edit_consolidation(cons, rest=10 * rest0, check=500), 500
    elif kind in ("viscous", "viscous+rest_1e-3"):
        if kind != "viscous":
            cons, check = _edit_consolidation(cons, rest=10 * rest0, check=500), 500
        m = float(re.search(r"vrms equal sqrt\(2\*c_ke/([0-9.e+-]+)\)", setup).group(1)) / n
        dt = float(re.search(r"timestep\s+([0-9.e+-]+)", setup).group(1))
        pre.append(f"fix             lgc_damp all viscous {m / (200 * dt):.6g}")
    elif kind == "gain_0.09+rest_1e-3":  # the fastest walls the scene check allows, relaxed rest
        cons, check = _edit_consolidation(cons, rest=10 * rest0, check=500), 500
        pre += [f"fix_modify      {w} servo/vel_max {vel * 0.09 / 0.0608:.6g}" for w in WALLS]
    elif kind == "fast_platens":
        pre += [f"fix_modify      {w} servo/vel_max {2 * vel:.6g}" for w in ("bottom", "top")]
    elif kind == "gentle_servo":
        near = "*".join(f"(abs(v_s_{w}/{sigma0:g}-1)<0.02)" for w in WALLS)
        pre += [f"variable        lgc_near equal {near}", "variable        a loop 100000", "label           la",
                "run             500", 'if              "${lgc_near} > 0.5" then "jump SELF ladone"',
                "next            a", "jump            SELF la", "label           ladone",
                *[f"fix_modify      {w} servo/ctrlParam {1 / 30:.6g} 0 0" for w in WALLS]]
    elif kind.startswith("settle_"):  # an integral term of N steps once every wall carries 0.9 sigma0
        kp = float(re.search(r" kp ([0-9.e+-]+)", setup).group(1))
        dt = float(re.search(r"timestep\s+([0-9.e+-]+)", setup).group(1))
        ki = kp / (int(kind.split("_")[1]) * dt)
        jam = "*".join(f"(v_s_{w}>{0.9 * sigma0:g})" for w in WALLS)
        pre += [f"variable        lgc_jam equal {jam}", "variable        a loop 100000", "label           la",
                f"run             {check}", 'if              "${lgc_jam} > 0.5" then "jump SELF ladone"',
                "next            a", "jump            SELF la", "label           ladone",
                *[f"fix_modify      {w} servo/ctrlParam {kp:g} {ki:.8g} 0" for w in WALLS]]
    elif kind == "fast_approach":
        hit = "+".join(f"(abs(v_s_{w})>{0.05 * sigma0:g})" for w in WALLS)
        pre += [*[f"fix_modify      {w} servo/vel_max {10 * vel:.6g}" for w in WALLS],
                f"variable        lgc_hit equal {hit}", "variable        a loop 100000", "label           la",
                "run             100", 'if              "${lgc_hit} > 0.5" then "jump SELF ladone"',
                "next            a", "jump            SELF la", "label           ladone",
                *[f"fix_modify      {w} servo/vel_max {vel:.6g}" for w in WALLS]]
    elif kind == "growth":
        a = math.sqrt(1.21 / 1.54)  # grains and box scaled by a; grains grow back by 1/a: e = 0.21
        _scale_specimen(dst, a)
        setup = (dst / "in.setup").read_text()
        pre += [f"variable        lgc_f equal {(1 / a) ** (1 / (20 * 501)):.17g}",
                "fix             lgc_grow all adapt 1 atom diameter v_lgc_f scale yes reset no",
                "variable        g loop 20", "label           lg", "run             500", "next            g",
                "jump            SELF lg", "unfix           lgc_grow"]
    cons = _edit_consolidation(cons, max_checks=max(1, max_steps // check))
    sample = _sample_line(cons)
    body = cons.replace(sample + "\n", "")
    (dst / "in.s1").write_text("\n".join(["include in.setup", sample, *pre, body]))
    return dst


def _scale_specimen(d: Path, a: float) -> None:
    """Scale the specimen's positions and diameters and the walls by ``a`` (a similar packing)."""
    text = (d / "specimen.data").read_text().split("\n")
    start = text.index("Atoms") + 2
    for i in range(start, len(text)):
        p = text[i].split()
        if len(p) == 7:
            p[2], p[4], p[5] = (f"{float(p[k]) * a:.15g}" for k in (2, 4, 5))
            text[i] = " ".join(p)
    (d / "specimen.data").write_text("\n".join(text))
    for w in WALLS:
        f = d / "walls" / f"{w}.stl"
        f.write_text(re.sub(r"vertex ([^\n]+)", lambda m: "vertex " + " ".join(
            f"{float(x) * a:.15g}" for x in m.group(1).split()), f.read_text()))
    setup = (d / "in.setup").read_text()
    setup = re.sub(r"com ([-0-9.e ]+) ctrlPV",
                   lambda m: "com " + " ".join(f"{float(x) * a:.15g}" for x in m.group(1).split()) + " ctrlPV", setup)
    (d / "in.setup").write_text(setup)


def run_variant(d: Path, sigma0: float, solid_area: float) -> dict:
    t0 = time.monotonic()
    with open(d / "screen.txt", "wb") as screen:  # raw bytes: an aborting engine may print garbage
        proc = subprocess.run(["liggghts", "-in", "in.s1", "-log", "log.s1"], cwd=d, stdout=screen,
                              stderr=subprocess.STDOUT)
    wall = time.monotonic() - t0
    log = (d / "log.s1").read_text(errors="replace") if (d / "log.s1").exists() else ""
    done = [line.split() for line in log.splitlines() if line.startswith("LIGGCHEM_CONSOLIDATED")]
    row = {"wall_s": wall, "exit": proc.returncode}
    f = d / "consolidation_samples.txt"
    a = np.loadtxt(f, skiprows=1, ndmin=2) if f.exists() and f.stat().st_size > 200 else np.empty((0, 10))
    if proc.returncode != 0 or not len(a):
        row.update(converged=False, note=f"engine exit {proc.returncode} after {len(a)} samples")
        return row
    n = int((d / "specimen.data").read_text().split("\n")[2].split()[0])
    s = np.abs(a[:, 4:8]) / sigma0
    reached = np.flatnonzero((s > 0.9).any(axis=1))
    last = a[-1]
    row.update(converged=bool(done) and float(done[-1][2]) > 0.5, steps=int(done[-1][1]) if done else int(last[0]),
               approach_steps=int(a[reached[0], 0]) if len(reached) else np.nan,
               porosity=1 - solid_area / (last[2] * last[3]), coordination=last[8] / n,
               worst_wall_dev=float(np.abs(s[-1] - 1).max()), v_rms=last[9])
    return row


SEEDS = (12345, 22345, 32345)
SEED_CELLS = {"1 MPa": "paper_biaxial", "100 kPa": "micp_untreated_dense"}
SEED_VARIANTS = {
    "current": [],
    "combined": ["cell.void_ratio=0.27", "consolidation.rest_ratio=1e-3", "consolidation.check_every=500"],
    "current_check1000": ["consolidation.check_every=1000"],
    "rest_1e-3": ["consolidation.rest_ratio=1e-3", "consolidation.check_every=500"],
    "e0.40+rest_1e-3": ["cell.void_ratio=0.40", "consolidation.rest_ratio=1e-3", "consolidation.check_every=500"],
}
SETTLE_COMMIT = "ba45c16"
"""The rows of the variant ``combined+settle`` (combined, and an integral term of 250 steps in the stage-1
servo once every wall carries 0.9 sigma0) were measured at this commit, with the scene option
``consolidation.settle_integral_steps = 250`` it had; the option was removed after them (it changes the
prepared state). Its stage-1 part is reproduced by the stage-1-only variant ``combined+settle_N``."""
SCENE_VARIANTS = {
    "combined": (SEED_VARIANTS["combined"], "current"),
    **{f"combined+settle_{n}": (SEED_VARIANTS["combined"], f"settle_{n}") for n in (250, 1000, 4000)},
}
"""Stage-1-only variants made by scene options: (overrides, the :func:`build` edit of their rendered deck)."""
SEED_COLUMNS = ["cell", "scene", "variant", "seed", "converged", "steps", "porosity", "coordination",
                "worst_wall_dev", "settle_eps_dev", "settle_eps_vol", "peak_q_MPa", "eps_a_at_peak", "final_q_MPa",
                "final_eps_v", "peak_q_late_MPa", "q_3_5_MPa", "shear_steps", "wall_s"]


def settling_strain(stage1: pd.DataFrame, sigma0: float) -> tuple[float, float]:
    """The specimen's shape change while it settles: (deviatoric, volumetric) strain from the first sample
    at which every wall carries 0.9 sigma0 (the packing has jammed) to the end of stage 1,
    ln(H/H_j) - ln(W/W_j) and ln(H/H_j) + ln(W/W_j) (negative deviatoric: flattened)."""
    walls = stage1[[c for c in stage1.columns if c.startswith("sigma_")]].to_numpy()
    jam = np.flatnonzero((walls > 0.9 * sigma0).all(axis=1))
    if not len(jam):
        return np.nan, np.nan
    w, h = stage1["width_m"].to_numpy(), stage1["height_m"].to_numpy()
    rh, rw = math.log(h[-1] / h[jam[0]]), math.log(w[-1] / w[jam[0]])
    return rh - rw, rh + rw


def shear_measures(macro: pd.DataFrame) -> tuple[float, float]:
    """From the macro curve: the peak of q after 0.5 % axial strain (the platens' start leaves a transient
    peak at 0.02 % in the 100 kPa cell) and the mean q over 3-5 % (MPa)."""
    ea, q = macro["eps_axial"].to_numpy(), macro["q_Pa"].to_numpy() / 1e6
    late, band = ea >= 0.005, (ea >= 0.03) & (ea <= 0.05)
    return (float(q[late].max()) if late.any() else np.nan), (float(q[band].mean()) if band.any() else np.nan)


def run_seed(cell: str, variant: str, seed: int, strain: float, where: Path) -> dict:
    """One end-to-end run (stage 1 and the shear to ``strain``) of ``cell``'s scene with ``variant``."""
    from liggchem import driver
    from liggchem.scene import load

    scene_name = SEED_CELLS[cell]
    scene = load(scene_name, [*SEED_VARIANTS[variant], f"cell.seed={seed}", f"shear.axial_strain_end={strain:g}",
                              "output.plots=false", "output.checkpoint_every=0"])
    run_dir = where / f"{scene_name}-{variant}-{seed}"
    shutil.rmtree(run_dir, ignore_errors=True)
    t0 = time.monotonic()
    summary = driver.run(scene, run_dir)
    wall = time.monotonic() - t0
    s1 = pd.read_csv(run_dir / "consolidation.csv")
    sh = summary.shear
    dev, vol = settling_strain(s1, scene.consolidation.stress)
    from liggchem.macro import read_macro_csv

    macro = read_macro_csv(run_dir / "macro.csv")
    return {"cell": cell, "scene": scene_name, "variant": variant, "seed": seed, "converged": summary.consolidated,
            "steps": summary.consolidation_steps, "porosity": summary.porosity_consolidated,
            "coordination": float(s1["coordination"].iloc[-1]), "worst_wall_dev": summary.stage1_worst_deviation,
            "settle_eps_dev": dev, "settle_eps_vol": vol,
            "peak_q_MPa": sh["peak_q_Pa"] / 1e6, "eps_a_at_peak": sh["eps_axial_at_peak"],
            "final_q_MPa": sh["final_q_Pa"] / 1e6, "final_eps_v": sh["final_eps_vol"],
            **dict(zip(("peak_q_late_MPa", "q_3_5_MPa"), shear_measures(macro))),
            "shear_steps": int(macro["step"].iloc[-1] - macro["step"].iloc[0]), "wall_s": wall}


def seeds_main(args) -> None:
    partial = OUT / "stage1_seeds.partial.csv"
    parts = [pd.read_csv(f) for f in (OUT / "stage1_seeds.csv", partial) if f.exists()]
    done = (pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()).reindex(columns=SEED_COLUMNS)
    done = done.drop_duplicates(["cell", "variant", "seed"], keep="last")
    where = Path(args.scratch) if args.scratch else Path(tempfile.mkdtemp(prefix="liggchem-stage1-seeds-"))
    OUT.mkdir(exist_ok=True)
    for cell in args.cells:
        for seed in args.seed_list:
            for variant in args.variants:
                if ((done["cell"] == cell) & (done["variant"] == variant) & (done["seed"] == seed)).any():
                    continue
                row = run_seed(cell, variant, seed, args.strain, where)
                print(row, flush=True)
                pd.DataFrame([row], columns=SEED_COLUMNS).to_csv(partial, mode="a", header=not partial.exists(),
                                                                 index=False)
                done = pd.concat([done, pd.DataFrame([row], columns=SEED_COLUMNS)], ignore_index=True)
    write_seed_table(done, args.strain)
    partial.unlink(missing_ok=True)


DEFAULTS_ENSEMBLE = ("current", "current_check1000")
ENSEMBLE_MEASURES = ("porosity", "coordination", "peak_q_late_MPa", "q_3_5_MPa", "final_q_MPa", "final_eps_v")
STATE = ("peak_q_MPa", "peak_q_late_MPa", "final_q_MPa", "q_3_5_MPa", "final_eps_v")
"""The shear measures a variant must keep within the current defaults' range over the seeds."""


def write_seed_table(table: pd.DataFrame, strain: float) -> None:
    """results/stage1_seeds.csv and .md: per seed, and per cell and variant the steps ratio against
    ``current`` on the same seeds and whether the state is unchanged (porosity within 0.002 of the same
    seed's current, peak q, final q and final eps_v within the current defaults' range over the seeds)."""
    table = table.copy()
    table["steps_ratio"] = np.nan
    for (cell, seed), g in table.groupby(["cell", "seed"]):
        ref = g[g["variant"] == "current"]
        if len(ref):
            table.loc[g.index, "steps_ratio"] = float(ref["steps"].iloc[0]) / g["steps"].astype(float)
    table = table.sort_values(["cell", "variant", "seed"])
    table.to_csv(OUT / "stage1_seeds.csv", index=False, float_format="%.6g")

    def span(x, scale=1.0, digits=3):
        return f"{scale * x.min():.{digits}g} to {scale * x.max():.{digits}g}"

    lines, zlines = [], []
    for (cell, variant), g in table.groupby(["cell", "variant"], sort=False):
        cur = table[(table["cell"] == cell) & (table["variant"] == "current")]
        ens = table[(table["cell"] == cell) & table["variant"].isin(DEFAULTS_ENSEMBLE)]
        seeds = g.merge(cur[["seed", "steps", "porosity", "coordination"]], on="seed", suffixes=("", "_cur"))
        dpor = (seeds["porosity"] - seeds["porosity_cur"]).abs().max()
        ok = [bool(dpor <= 0.002)] + [bool(g[c].between(cur[c].min(), cur[c].max()).all()) for c in STATE]
        ratio = seeds["steps_cur"].sum() / seeds["steps"].sum() if len(seeds) else np.nan
        lines.append(f"| {cell} | {variant} | {len(g)} | {int(g['steps'].min())}-{int(g['steps'].max())} | "
                     f"{ratio:.2f} ({(seeds['steps_cur'] / seeds['steps']).min():.2f}) | {dpor:.4f} | "
                     f"{span(g['coordination'])} | {span(g['peak_q_MPa'])} | {span(g['peak_q_late_MPa'])} | "
                     f"{span(g['final_q_MPa'])} | {span(g['q_3_5_MPa'])} | {span(g['final_eps_v'], 100)} | "
                     f"{span(g['settle_eps_dev'], 100, 2)} | "
                     + " ".join("yes" if v else "NO" for v in ok) + " |")
        z = {c: (g[c].mean() - ens[c].mean()) / (ens[c].std() * math.sqrt(1 / len(g) + 1 / len(ens)))
             for c in ENSEMBLE_MEASURES}
        zlines.append(f"| {cell} | {variant} | {ratio:.2f} | " + " | ".join(
            f"{g[c].mean():.4g} ({z[c]:+.1f})" for c in ENSEMBLE_MEASURES)
            + f" | {max(abs(v) for v in z.values()):.1f} |")
    head = (f"# Stage 1 on three seeds, end to end (`benchmarks/stage1.py --seeds`)\n\n{time.strftime('%Y-%m-%d')}, "
            f"{platform.machine()}, 2 cores shared with other jobs (the steps are deterministic, the wall times "
            f"are not), one run at a time; shear to {100 * strain:g} % axial strain (past the peak). Variants (scene "
            f"overrides): " + "; ".join(f"{k}: {' '.join(v) or 'the defaults'}" for k, v in SEED_VARIANTS.items())
            + f"; combined+settle: combined and an integral term of 250 steps in the stage-1 servo once every wall "
            f"carries 0.9 sigma0 (measured at commit {SETTLE_COMMIT} with its scene option "
            "consolidation.settle_integral_steps = 250, removed since). steps_ratio = current / variant on the same "
            "seed; settle_eps_dev: ln(H/H_j) - ln(W/W_j) from the first sample at which every wall carries 0.9 "
            "sigma0 to the end of stage 1 (the shape change while the packing settles; negative: flattened); "
            "peak_q_late: the peak after 0.5 % axial strain; q_3_5: the mean q over 3-5 %.\n\n")
    summary = ["## Against the defaults' ensemble\n",
               f"The mean over the seeds of each measure, and in brackets z = (mean - mean of the defaults' "
               f"ensemble) / (its standard deviation * sqrt(1/n + 1/n_ensemble)); the ensemble: the runs of "
               f"{' and '.join(DEFAULTS_ENSEMBLE)} (the defaults, and the defaults cut into other runs: a "
               "round-off perturbation). |z| of 3 or more is a change beyond the chaotic scatter.\n",
               "| cell | variant | fewer steps | " + " | ".join(ENSEMBLE_MEASURES) + " | largest abs(z) |",
               "|---|---|---|" + "---|" * len(ENSEMBLE_MEASURES) + "---|", *zlines, "",
               "## Against the defaults on the same seeds (issue 30's criterion)\n",
               "| cell | variant | seeds | steps | steps ratio, sum over seeds (worst seed) | largest porosity "
               "change | coordination | peak q (MPa) | peak q after 0.5 % | final q (MPa) | mean q 3-5 % | "
               "final eps_v (%) | settle_eps_dev (%) | porosity within 0.002; " + ", ".join(STATE)
               + " within current's range over the seeds |",
               "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|", *lines, "", "## Every run\n"]
    cols = ["cell", "variant", "seed", "converged", "steps", "steps_ratio", "porosity", "coordination",
            "worst_wall_dev", "settle_eps_dev", "peak_q_MPa", "eps_a_at_peak", "peak_q_late_MPa", "final_q_MPa",
            "q_3_5_MPa", "final_eps_v", "shear_steps", "wall_s"]
    shown = table.astype(object).where(table.notna(), "")
    (OUT / "stage1_seeds.md").write_text(head + "\n".join(summary) + "\n"
                                         + "\n".join(markdown_rows(shown, cols, digits=4)) + "\n")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the current deck and rest_1e-3 only")
    ap.add_argument("--cells", nargs="+", choices=["1 MPa", "100 kPa"], default=["1 MPa", "100 kPa"],
                    help="the cells to run (and the loose 100 kPa rows with '100 kPa')")
    ap.add_argument("--only", nargs="+", help="these variants only (and 'current' for the ratios)")
    ap.add_argument("--max-steps", type=int, default=450_000, help="give up a variant after this many steps")
    ap.add_argument("--table-only", action="store_true",
                    help="rewrite results/stage1.md from results/stage1.csv and the rows of an interrupted "
                         "run (results/stage1.partial.csv), running nothing")
    ap.add_argument("--no-current", action="store_true", help="with --only: not the current deck (its steps "
                    "are taken from results/stage1.csv)")
    ap.add_argument("--parallel", type=int, default=2, help="variants run at a time")
    ap.add_argument("--seeds", action="store_true", help="the scene options end to end on three seeds "
                    "(results/stage1_seeds.md)")
    ap.add_argument("--seed-list", type=int, nargs="+", default=list(SEEDS), help="with --seeds: the seeds")
    ap.add_argument("--variants", nargs="+", default=list(SEED_VARIANTS), choices=list(SEED_VARIANTS),
                    help="with --seeds: the variants")
    ap.add_argument("--strain", type=float, default=0.05, help="with --seeds: the shear's axial strain")
    ap.add_argument("--scratch", help="with --seeds: the run directories' parent (default: a new temporary one)")
    args = ap.parse_args(argv)
    if args.seeds:
        seeds_main(args)
        return
    if args.table_only:
        parts = [pd.read_csv(f) for f in (OUT / "stage1.csv", OUT / "stage1.partial.csv") if f.exists()]
        table = pd.concat(parts, ignore_index=True).drop_duplicates(["cell", "variant"], keep="last")
        (OUT / "stage1.partial.csv").unlink(missing_ok=True)
        write_table(table, args.max_steps)
        return
    import json

    cells = {k: v for k, v in {"1 MPa": ("paper_biaxial", 1e6), "100 kPa": ("micp_untreated_dense", 1e5)}.items()
             if k in args.cells}
    kinds = ["current", "rest_1e-3"] if args.quick else list(KINDS)
    if args.only:
        kinds = [*([] if args.no_current else ["current"]), *[k for k in args.only if k != "current"]]
    unknown = [k for k in kinds if k not in KINDS and k not in SCENE_VARIANTS]  # (settle_N: on top of combined)
    if unknown:
        ap.error(f"unknown variant(s) {unknown}: {sorted(KINDS)} or {sorted(SCENE_VARIANTS)}")
    jobs = []
    with tempfile.TemporaryDirectory(prefix="liggchem-stage1-") as tmp:
        tmp = Path(tmp)
        for label, (scene, sigma0) in cells.items():
            seed = [f"cell.seed={SEEDS[0]}"]
            base = render(scene, tmp / f"{scene}-render", seed)
            dense = (render(scene, tmp / f"{scene}-dense", [*seed, "cell.void_ratio=0.27"])
                     if "dense_generation" in kinds else None)
            for kind in kinds:
                if kind == "fast_approach" and sigma0 >= 1e6:
                    continue
                src = dense if kind == "dense_generation" else base
                if kind in SCENE_VARIANTS:  # the scene options, and the deck edit on top of them
                    overrides, edit = SCENE_VARIANTS[kind]
                    src = render(scene, tmp / f"{scene}-{kind}-render", [*seed, *overrides])
                    solid = json.loads((src / "deck.json").read_text())["solid_area_m2"]
                    jobs.append((label, scene, kind, build(edit, src, tmp / f"{scene}-{kind}", sigma0,
                                                           args.max_steps), sigma0, solid))
                    continue
                solid = json.loads((src / "deck.json").read_text())["solid_area_m2"]
                d = build(kind, src, tmp / f"{scene}-{kind}", sigma0, args.max_steps)
                jobs.append((label, scene, kind, d, sigma0, solid))
        if not args.quick and not args.only and "100 kPa" in args.cells:
            base = render("micp_untreated_loose", tmp / "loose-render", [])
            solid = json.loads((base / "deck.json").read_text())["solid_area_m2"]
            for kind in ("current", "rest_1e-3"):
                jobs.append(("100 kPa loose", "micp_untreated_loose", kind,
                             build(kind, base, tmp / f"loose-{kind}", 1e5, args.max_steps), 1e5, solid))
        partial = OUT / "stage1.partial.csv"
        partial.unlink(missing_ok=True)

        def one(j):
            row = {"cell": j[0], "scene": j[1], "variant": j[2], **run_variant(j[3], j[4], j[5])}
            print(row, flush=True)
            pd.DataFrame([row], columns=COLUMNS).to_csv(partial, mode="a", header=not partial.exists(), index=False)
            return row

        OUT.mkdir(exist_ok=True)
        with ThreadPoolExecutor(args.parallel) as pool:
            rows = list(pool.map(one, jobs))
        partial.unlink(missing_ok=True)
    table = pd.DataFrame(rows, columns=COLUMNS)
    if (args.only or len(args.cells) < 2) and (OUT / "stage1.csv").exists():  # merge into the previous table
        old = pd.read_csv(OUT / "stage1.csv")
        keep = ~old.set_index(["cell", "variant"]).index.isin(table.set_index(["cell", "variant"]).index)
        table = pd.concat([old[keep], table], ignore_index=True)
    write_table(table, args.max_steps)
    print(table.to_string())


def write_table(table: pd.DataFrame, max_steps: int) -> None:
    """results/stage1.csv and .md, with steps_ratio = current / variant per cell."""
    table = table.copy()
    table["steps_ratio"] = np.nan
    for cell in table["cell"].unique():
        ref = table[(table["cell"] == cell) & (table["variant"] == "current")]
        if len(ref):
            mine = table["cell"] == cell
            table.loc[mine, "steps_ratio"] = float(ref["steps"].iloc[0]) / table.loc[mine, "steps"].astype(float)
    table = table.sort_values(["cell", "steps_ratio"], ascending=[True, False], na_position="last")
    OUT.mkdir(exist_ok=True)
    table.to_csv(OUT / "stage1.csv", index=False, float_format="%.6g")
    head = (f"# Stage 1 variants (`benchmarks/stage1.py`)\n\n{time.strftime('%Y-%m-%d')}, {platform.machine()}, "
            f"{platform.processor() or 'cpu'}, 2 cores shared with other jobs (the steps are deterministic, "
            f"the wall times are not), two variants at a time; seed 12345 of each scene; a variant that has "
            f"not converged after {max_steps} steps is stopped (converged False). steps_ratio = current / "
            f"variant (above 1: fewer steps); approach_steps: steps until the first wall reached 0.9 sigma0. "
            f"Rows from several invocations (`--only` merges into the previous table): the current rows are of "
            f"2026-12-16 (seed 12345's current deck at 1 MPa: 82,000 steps then, 80,000 on 2026-12-25, "
            f"results/stage1_seeds.md), the combined rows of 2026-12-25.\n\n")
    cols = ["cell", "variant", "converged", "steps", "steps_ratio", "approach_steps", "porosity", "coordination",
            "worst_wall_dev", "v_rms", "wall_s", "note"]
    shown = table.copy()
    for c in ("steps", "approach_steps"):
        shown[c] = shown[c].astype("Int64")
    shown = shown.astype(object).where(shown.notna(), "")
    (OUT / "stage1.md").write_text(head + "\n".join(markdown_rows(shown, cols, digits=4)) + "\n")


if __name__ == "__main__":
    main()
