"""Loose packings with the calibrated MICP bonds: what is missing? (issue 29, item 3; docs/micp.md,
"Loose packings").

The paper's MICP cell (2500 grains, sigma0 = sigma3 = 100 kPa, I = 1e-3, 8 % strain; loose: grain
friction 0.5 while consolidating, dense: 0), untreated and treated for 3.5 days with the calibrated
preset, and variants that each change one physical ingredient at the same calcite content:

- ``S0.3`` / ``S0.6``: the two ends of the strength range the laboratory evidence allows;
- ``gap0.25``: bonds also across gaps up to 0.25 min(r_i, r_j) (micp.gap_tolerance, default 0.05):
  calcite bridging near-contacts, which a loose packing has more of than contacts;
- ``S2``: a strength of 2 MPa, to find how strong the bonds must be before the loose cell gains.

Every run of one (packing, seed) starts from one stored consolidation (``--stage1-cache``). Besides
the peak ratio, each run gives q at fixed strains against the untreated curve of the same packing and
seed (the gain before the loose cell's compaction plateau), the state the shear starts from (sigma3
and coordination of the first sample: the bonded session re-reads the consolidated state) and when
the bonds break (from the bond table's break steps).

    python benchmarks/micp_loose.py [--seeds 12345 22345 32345] [--grains 2500] [--variants ...]
        [--packings loose dense] [--jobs 2] [--work DIR] [--name micp_loose] [--report-only]
    python benchmarks/micp_loose.py --cause [--grains 300] [--seeds 12345]

Writes benchmarks/results/NAME.{csv,md,png} (machine, date and settings recorded; NAME micp_loose
unless ``--name``). ``--cause``: why the bonded session's settle lost the loose cell's confinement
(the tangential history lost at the re-read, or the friction of the settle), on a small cell by
hand in the engine: NAME_cause.md.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from liggchem import __version__ as liggchem_version  # noqa: E402
from liggchem.hpc.batch import Task, run_in_waves  # noqa: E402
from liggchem.rundir import Run  # noqa: E402
from micp_calibration import mass_fractions  # noqa: E402
from tables import markdown_rows  # noqa: E402

HERE = Path(__file__).resolve().parent
SEEDS = (12345, 22345, 32345)
VARIANTS = {
    "untreated": {},
    "calibrated": {"micp.preset": "calibrated"},
    "S0.3": {"micp.preset": "calibrated", "micp.tensile_strength": 3e5, "micp.shear_strength": 3e5},
    "S0.6": {"micp.preset": "calibrated", "micp.tensile_strength": 6e5, "micp.shear_strength": 6e5},
    "gap0.25": {"micp.preset": "calibrated", "micp.gap_tolerance": 0.25},
    "S2": {"micp.preset": "calibrated", "micp.tensile_strength": 2e6, "micp.shear_strength": 2e6},
}
STRAINS = (0.002, 0.005, 0.01, 0.02, 0.04, 0.08)
"""q is compared with the untreated run at these axial strains (mean over +-0.05 % of strain)."""


def overrides(args, packing: str, variant: str, seed: int) -> tuple[str, ...]:
    o = [f"cell.n_grains={args.grains}", f"cell.seed={seed}", "output.plots=false",
         f"shear.axial_strain_end={args.strain:g}"]
    o += [f"{k}={v!r}" if isinstance(v, str) else f"{k}={v:g}" for k, v in VARIANTS[variant].items()]
    return tuple(o)


def scene_of(packing: str, variant: str) -> str:
    return f"micp_{'untreated' if variant == 'untreated' else 'treated'}_{packing}"


def run_dir(work: Path, packing: str, variant: str, seed: int) -> Path:
    return work / f"{packing}-{variant}-seed{seed}"


def q_at(m: pd.DataFrame, eps: float, half: float = 5e-4) -> float:
    w = (m["eps_axial"] >= eps - half) & (m["eps_axial"] <= eps + half)
    return float(m["q_Pa"][w].mean()) / 1e3 if w.any() else float("nan")


def metrics(path: Path) -> dict:
    run = Run.open(path)
    m, ch, summ = run.macro, run.chemistry.attrs, run.summary
    c = float(ch.get("c_treat_kg_m3", 0.0))
    n_grains = int(run.scene.cell.n_grains)
    row = {"peak_q_kPa": float(summ.get("peak_q_Pa", m["q_Pa"].max())) / 1e3,
           "eps_a_at_peak_pct": 100 * float(summ.get("eps_axial_at_peak", np.nan)),
           "final_eps_v_pct": 100 * float(m["eps_vol"].iloc[-1]), "min_eps_v_pct": 100 * float(m["eps_vol"].min()),
           "sigma3_first_kPa": float(m["sigma3_Pa"].iloc[0]) / 1e3,
           "coordination_first": float(m["coordination"].iloc[0]),
           "coordination_after_0.1pct": float(m.loc[m["eps_axial"] >= 0.001, "coordination"].iloc[0]),
           "porosity_first": float(m["porosity"].iloc[0]),
           "calcite_kg_m3": c, "w_pct": 100 * mass_fractions(c)[0],
           "bonds_created": int(ch.get("n_bonds_created", 0)),
           "bonds_per_grain": 2 * int(ch.get("n_bonds_created", 0)) / n_grains,
           "rms_sigma3_dev_pct": 100 * float(summ.get("rms_sigma3_deviation", np.nan)),
           "wall_s": float(run.attrs.get("wall_clock_s", np.nan))}
    for e in STRAINS:
        row[f"q_{100 * e:g}pct_kPa"] = q_at(m, e)
    if "bonds" in run.chemistry and len(run.chemistry["bonds"]):
        b = run.chemistry["bonds"]
        broken = b["break_mode"].to_numpy() > 0
        step0 = int(m["step"].iloc[0])
        steps = m["step"].to_numpy()
        eps = m["eps_axial"].to_numpy()
        eps_break = np.interp(b["break_step"].to_numpy()[broken], steps, eps, left=0.0)
        row["bonds_broken"] = int(broken.sum())
        row["broken_before_shear"] = int(np.count_nonzero(b["break_step"].to_numpy()[broken] <= step0))
        for e in (0.001, 0.005, 0.02):
            row[f"broken_by_{100 * e:g}pct_frac"] = float(np.count_nonzero(eps_break <= e)) / max(len(b), 1)
        row["eps_half_broken_pct"] = (100 * float(np.sort(eps_break)[len(b) // 2 - 1])
                                      if broken.sum() >= len(b) // 2 and len(b) >= 2 else float("nan"))
        r = b["radius_m"].to_numpy()
        row["bond_radius_mean_um"] = 1e6 * float(r.mean())
    return row


def table(work: Path, todo) -> pd.DataFrame:
    rows = []
    for packing, variant, seed in todo:
        path = run_dir(work, packing, variant, seed)
        try:
            if Run.open(path).status != "finished":
                continue
        except Exception:
            continue
        rows.append({"packing": packing, "variant": variant, "seed": seed, **metrics(path)})
    t = pd.DataFrame(rows)
    if t.empty:
        return t
    base = t[t["variant"] == "untreated"].set_index(["packing", "seed"])
    key = list(zip(t["packing"], t["seed"]))
    t["peak_ratio"] = t["peak_q_kPa"] / np.array([base["peak_q_kPa"].get(k, np.nan) for k in key])
    for e in STRAINS:
        col = f"q_{100 * e:g}pct_kPa"
        t[f"gain_{100 * e:g}pct"] = t[col] / np.array([base[col].get(k, np.nan) for k in key])
    return t


def figure(work: Path, t: pd.DataFrame, path: Path) -> None:
    packings = sorted(t["packing"].unique())
    fig, axes = plt.subplots(2, len(packings), figsize=(6.5 * len(packings), 7.5), dpi=100, squeeze=False)
    colours = dict(zip(VARIANTS, ("k", "tab:red", "tab:orange", "tab:brown", "tab:blue", "tab:purple")))
    seed0 = int(t["seed"].min())
    for col, packing in enumerate(packings):
        for variant in VARIANTS:
            p = run_dir(work, packing, variant, seed0)
            if not (p / "results.h5").exists():
                continue
            run = Run.open(p)
            m = run.macro
            axes[0, col].plot(100 * m["eps_axial"], m["q_Pa"] / 1e3, color=colours[variant], lw=0.9, label=variant)
            if variant != "untreated":
                axes[1, col].plot(100 * m["eps_axial"], m["bonds_intact"], color=colours[variant], lw=0.9,
                                  label=variant)
        axes[0, col].set_title(f"{packing}, seed {seed0}", fontsize=9)
        axes[0, col].set_ylabel("q (kPa)")
        axes[1, col].set_ylabel("intact bonds")
        axes[1, col].set_xlabel("axial strain (%)")
        for r in (0, 1):
            axes[r, col].grid(alpha=0.3)
            axes[r, col].legend(fontsize=7)
    fig.suptitle("MICP, 3.5 d, sigma3 = 100 kPa: calibrated bonds and one-ingredient variants", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


# -- why the re-read lost the loose cell's confinement (--cause) ------------------------------------

CAUSE_SETTLE = 2000
"""Steps of each settling experiment (the pipeline's micp.settle_steps)."""


def engine_rows(text: str) -> list[list[float]]:
    """The thermo rows (step atoms ke s_left s_right s_bottom s_top contacts) of an engine's output."""
    rows, on = [], False
    for line in text.splitlines():
        words = line.split()
        if words[:1] == ["Step"]:
            on = True
        elif line.startswith("Loop time"):
            on = False
        elif on and len(words) >= 8 and words[0].isdigit():
            rows.append([float(w) for w in words[:8]])
    return rows


def engine(deck: str, cwd: Path) -> str:
    import subprocess

    (cwd / "in.cause").write_text(deck)
    r = subprocess.run(["liggghts", "-in", "in.cause", "-log", "none"], cwd=cwd, capture_output=True, text=True)
    if r.returncode:
        raise RuntimeError(f"liggghts failed in {cwd}:\n{r.stdout[-2000:]}")
    return r.stdout


def cause(args) -> int:
    """The loose MICP cell at ``--grains`` (default 300 here): stage 1 by hand in one engine, written both
    as a restart file (the contacts' tangential history kept) and as a data file (lost, as in the bonded
    session), then each read back and settled CAUSE_SETTLE steps under the consolidation servos with stage
    1's grain friction (0.5) or the shear's (0.23). Writes benchmarks/results/NAME_cause.md."""
    import re
    import shutil

    from liggchem import driver
    from liggchem.pipeline.progress import Progress
    from liggchem.scene import load

    n = args.grains if args.grains != 2500 else 300
    work = args.work / f"cause-{n}"
    shutil.rmtree(work, ignore_errors=True)
    scene = load(scene_of("loose", "untreated"), [f"cell.n_grains={n}", f"cell.seed={args.seeds[0]}",
                                                  "output.plots=false", "shear.axial_strain_end=0.001"])
    driver.run(scene, work / "pipeline", progress=Progress(None))  # its decks, walls and consolidated wall files
    run = work / "pipeline"
    s1 = work / "stage1"
    s1.mkdir()
    for name in ("in.setup", "in.consolidate", "specimen.data"):
        shutil.copy(run / name, s1 / name)
    shutil.copytree(run / "walls", s1 / "walls")
    mu0, mu = scene.consolidation.friction, scene.contact.friction
    engine("include in.setup\ncompute lgc_cause all pair/gran/local id force_normal force_tangential\n"
           "include in.consolidate\nwrite_restart stage1.restart\n"
           "dump lgc_cause all local 1 contacts.dump " + " ".join(f"c_lgc_cause[{k}]" for k in range(1, 10))
           + "\nrun 0\nwrite_data stage1.data\n", s1)
    c = np.loadtxt(s1 / "contacts.dump", skiprows=9, ndmin=2)
    fn, ft = np.linalg.norm(c[:, 3:6], axis=1), np.linalg.norm(c[:, 6:9], axis=1)
    ratio = ft[fn > 0] / fn[fn > 0]
    residual, load_sum = np.zeros((n + 1, 3)), np.zeros(n + 1)
    for row in c:
        i, j = int(row[0]), int(row[1])
        residual[i] += row[6:9]
        residual[j] -= row[6:9]
        load_sum[i] += np.linalg.norm(row[3:6])
        load_sum[j] += np.linalg.norm(row[3:6])
    held = load_sum > 0
    setup = (s1 / "in.setup").read_text()
    setup = re.sub(r"walls/(\w+)\.stl", r"walls/treated_\1.stl", setup)  # the walls at their consolidated positions
    for wall in (run / "walls").glob("treated_*.stl"):
        shutil.copy(wall, s1 / "walls" / wall.name)
    rows = []
    for history, read in (("kept (read_restart)", "read_restart    stage1.restart"),
                          ("lost (read_data)", "read_data       stage1.data")):
        for friction in (mu0, mu):
            deck = setup.replace("read_data       specimen.data", read)
            deck = re.sub(r"(coefficientFriction peratomtypepair 2 0 0 0) [0-9.eE+-]+", rf"\1 {friction:g}", deck)
            out = engine_rows(engine(deck + f"\nthermo 200\nrun {CAUSE_SETTLE}\n", s1))
            end, peak_ke = out[-1], max(r[2] for r in out)
            rows.append({"tangential history": history, "settle friction": friction,
                         "walls after the settle (kPa, l/r/b/t)": "/".join(f"{v / 1e3:.1f}" for v in end[3:7]),
                         "coordination, stage 1 end -> settled": f"{out[0][7] / n:.3f} -> {end[7] / n:.3f}",
                         "largest kinetic energy (J)": f"{peak_ke:.2g}"})
    # the same restart file under the shear deck instead (as a run without the re-read: the friction drops at
    # the shear's start, the platens driven, the lateral walls on their PI servo)
    start = [line for line in (run / "in.liggchem").read_text().splitlines() if line.startswith("variable        lgc0_")]
    shutil.copy(run / "in.shear", s1 / "in.shear")
    deck = setup.replace("read_data       specimen.data", "read_restart    stage1.restart")
    out = engine_rows(engine(deck + "\nrun 0\n" + "\n".join(start) + f"\ninclude in.shear\nthermo 200\nrun {CAUSE_SETTLE}\n",
                             s1))
    end = out[-1]
    rows.append({"tangential history": "kept (read_restart), then the shear deck", "settle friction": mu,
                 "walls after the settle (kPa, l/r/b/t)": "/".join(f"{v / 1e3:.1f}" for v in end[3:7]),
                 "coordination, stage 1 end -> settled": f"{out[0][7] / n:.3f} -> {end[7] / n:.3f}",
                 "largest kinetic energy (J)": f"{max(r[2] for r in out):.2g}"})
    kn = float(re.search(r"property/global kn peratomtypepair 2 (\S+)", setup).group(1))
    kt = float(re.search(r"property/global kt peratomtypepair 2 (\S+)", setup).group(1))
    elastic = float(np.sum(0.5 * fn**2 / kn + 0.5 * ft**2 / kt))
    t = pd.DataFrame(rows)
    lines = [f"# Why the MICP re-read lost the loose cell's confinement (benchmarks/micp_loose.py --cause)", "",
             f"Tabulated {dt.date.today()}; {platform.machine()}, liggchem {liggchem_version}. Command: "
             f"`python benchmarks/micp_loose.py --cause --grains {n} --seeds {args.seeds[0]}`. The loose untreated "
             f"MICP cell ({n} grains, prepared with grain friction {mu0:g}, sigma0 = 100 kPa), stage 1 by hand in "
             "one engine (its decks from the pipeline's run), then four settling runs of "
             f"{CAUSE_SETTLE} steps under the four consolidation servos (kp 1, vel_max "
             f"{scene.consolidation.vel_max:g} m/s), each from stage 1's end: read back from a restart file "
             "(the contacts' tangential springs kept) or from a data file (lost, as in the bonded session), "
             f"at stage 1's grain friction ({mu0:g}) or the shear's ({mu:g}).", "",
             f"At stage 1's end: {len(c)} contacts, |Ft|/|Fn| mean {ratio.mean():.2f}, median "
             f"{np.median(ratio):.2f}; {100 * np.mean(ratio > mu):.0f} % of the contacts above {mu:g} and "
             f"{100 * np.mean(ratio > 0.98 * mu0):.0f} % at {mu0:g}. Without its tangential forces a grain "
             f"is left a net force of {np.median(np.linalg.norm(residual[held], axis=1) / load_sum[held]):.2f} "
             "(median) of the sum of its normal forces. The contacts' elastic energy: "
             f"{elastic:.2g} J. The last row: the same restart file, then the first session's shear deck (the "
             "friction drops at the shear's start, as in a run without the re-read; platens driven, lateral walls "
             f"on their PI servo) for {CAUSE_SETTLE} steps.", "", *markdown_rows(t), ""]
    args.results.mkdir(parents=True, exist_ok=True)
    (args.results / f"{args.name}_cause.md").write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS))
    ap.add_argument("--grains", type=int, default=2500)
    ap.add_argument("--strain", type=float, default=0.08)
    ap.add_argument("--packings", nargs="+", default=["loose", "dense"], choices=["loose", "dense"])
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--work", type=Path, default=HERE / "scratch" / "micp_loose")
    ap.add_argument("--results", type=Path, default=HERE / "results")
    ap.add_argument("--name", default="micp_loose", help="results file stem (benchmarks/results/NAME.{csv,md,png})")
    ap.add_argument("--report-only", action="store_true")
    ap.add_argument("--cause", action="store_true", help="the re-read experiments on a small loose cell (NAME_cause.md)")
    args = ap.parse_args()
    if args.cause:
        return cause(args)
    variants = ["untreated", *[v for v in args.variants if v != "untreated"]]
    todo = [(p, v, s) for p in args.packings for s in args.seeds for v in variants]
    start = time.monotonic()
    if not args.report_only:
        cache = ("--stage1-cache", str((args.work / "stage1-cache").absolute()))
        tasks = [Task(f"{p} {v} seed {s}", scene_of(p, v), run_dir(args.work, p, v, s), overrides(args, p, v, s), cache)
                 for p, v, s in todo]
        run_in_waves(tasks, [(p, s) for p, _, s in todo], jobs=args.jobs)
    elapsed = time.monotonic() - start
    seeds = sorted(set(SEEDS) | set(args.seeds))  # each (packing, variant, seed) once: the ratios divide by one row
    t = table(args.work, [(p, v, s) for p in ("loose", "dense") for s in seeds for v in VARIANTS])
    if t.empty:
        print("no finished runs")
        return 0
    args.results.mkdir(parents=True, exist_ok=True)
    t.to_csv(args.results / f"{args.name}.csv", index=False)
    figure(args.work, t, args.results / f"{args.name}.png")
    cols = [c for c in t.columns if c not in ("seed", "packing", "variant")]
    means = t.groupby(["packing", "variant"], sort=False)[cols].mean().reset_index()
    lines = ["# Loose packings with the calibrated MICP bonds (benchmarks/micp_loose.py)", "",
             f"Tabulated {dt.date.today()}; {platform.machine()}, {os.cpu_count()} cores shared with other jobs, "
             f"runs under nice 19, {args.jobs} at a time; {elapsed:.0f} s for this invocation. Command: "
             f"`python benchmarks/micp_loose.py --grains {args.grains} --seeds {' '.join(map(str, args.seeds))} "
             f"--packings {' '.join(args.packings)} --variants {' '.join(variants)} --jobs {args.jobs}"
             f"{'' if args.name == 'micp_loose' else ' --name ' + args.name}` (liggchem {liggchem_version}). "
             f"Scenes micp_(un)treated_(loose|dense) (3.5 d, sigma3 = 100 kPa, {args.strain:g} strain, "
             "cell.generator = 'rearrange') with micp.preset = 'calibrated' and the variant's fields. gain_X: mean q "
             "over X +- 0.05 % of axial strain over the untreated run's (same packing and seed); broken_by: fraction "
             "of the bonds created broken by that strain; sigma3_first / coordination_first: the first sample of "
             "the shear (after the bonded session's 2000 settling steps).", "",
             "## Means over seeds", "", *markdown_rows(means, digits=3), "", "## Every run", "",
             *markdown_rows(t.assign(seed=t["seed"].astype(str)), digits=4), "", f"![loose]({args.name}.png)", ""]
    (args.results / f"{args.name}.md").write_text("\n".join(lines))
    print("\n".join(lines[:8 + len(means)]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
