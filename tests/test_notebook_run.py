"""One short real run as a notebook user makes it (issue 26 items 5 and 6): ``logging.basicConfig``
and ``progress=True``, a callback feeding a progress bar, ``-W error::ResourceWarning``; then the
run read back: its view, typed summary, chemistry tables, grain-scale analysis and xarray export.

The run (120 grains, 0.6 % axial strain in 3 chunks, a snapshot every chunk) takes about 15 s of
engine time, in a child interpreter so that the warning filter and the logging set-up are its own.
"""

import json
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pandas as pd
import pytest

import liggchem as lc
from conftest import needs_liggghts

pytestmark = [pytest.mark.slow, pytest.mark.engine, needs_liggghts]

ROOT = Path(__file__).resolve().parent.parent

SCRIPT = textwrap.dedent("""
    import json, logging, math, sys
    import liggchem as lc
    from liggchem.scene import derive

    logging.basicConfig(level=logging.INFO, stream=sys.stdout, format="APP %(message)s")
    scene = lc.Scene.load("default", set={"cell.n_grains": 120, "shear.axial_strain_end": 0.006,
                                          "output.sample_every": 100, "output.plots": False,
                                          "consolidation.check_every": 1000, "consolidation.rest_ratio": 1e-3,
                                          "output.atoms_every": 1})
    scene = scene.with_values(**{"shear.chunk_steps": math.ceil(derive(scene).shear_steps / 3)})
    events = []
    lc.run(scene, sys.argv[1], progress=True, callback=lambda e: events.append([e.kind, e.message, e.data]))
    with open(sys.argv[2], "w") as fh:
        json.dump(events, fh, default=str)
""")


@pytest.fixture(scope="module")
def notebook_run(tmp_path_factory):
    """(run directory, events, stdout, stderr) of the run."""
    base = tmp_path_factory.mktemp("nb")
    out, events = base / "run", base / "events.json"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-W", "error::ResourceWarning", "-c", SCRIPT, str(out), str(events)],
                          capture_output=True, text=True, env=env, timeout=600, cwd=base)
    assert done.returncode == 0, done.stderr[-3000:]
    return out, json.loads(events.read_text()), done.stdout, done.stderr


def test_no_resource_warning_in_a_run(notebook_run):
    """Every file and pipe of the run is closed (a warning would be printed as 'Exception ignored')."""
    _, _, _, err = notebook_run
    assert "ResourceWarning" not in err and "unclosed" not in err, err[-2000:]


def test_progress_lines_print_once_and_every_chunk(notebook_run):
    """Under ``logging.basicConfig`` a line goes to the application's handler only, once; a 3-chunk
    shear prints 1/3, 2/3 and 3/3; stage 1's lines carry their estimated total."""
    _, _, out, err = notebook_run
    lines = out.splitlines()
    shear = [line for line in lines if line.startswith("APP shear  ")]
    assert [line.split()[2] for line in shear] == ["1/3", "2/3", "3/3"], lines
    assert len(lines) == len(set(lines))  # no line twice
    assert not [line for line in err.splitlines() if "stage 1" in line or "shear" in line]  # none on stderr
    assert any(" of ~" in line for line in lines if line.startswith("APP stage 1  step"))


def test_a_progress_bar_from_events_rises_to_one_in_each_stage(notebook_run):
    out, events, _, _ = notebook_run
    by_stage: dict[str, list[float]] = {}
    for kind, message, data in events:
        assert 0.0 <= data["fraction"] <= 1.0 and data["stage"], (kind, message)
        by_stage.setdefault(data["stage"], []).append(data["fraction"])
    assert list(by_stage) == ["consolidate", "shear"]
    for stage, fractions in by_stage.items():
        assert all(b >= a for a, b in zip(fractions, fractions[1:])), (stage, fractions)
        assert fractions[-1] == 1.0 and fractions[0] == 0.0
    run = lc.Run.open(out)
    steps = run.attrs_of("consolidation")["steps"]
    checks = [d for k, _, d in events if k == "consolidation" and "v_rms" in d]
    assert checks and all(int(d["total_steps"]) >= int(d["step"]) for d in checks)
    # the estimate is an estimate: once made, it is of the order of the real length, not the cap
    estimated = [int(d["total_steps"]) for d in checks if d.get("estimated") is True]
    assert estimated and 0.2 * steps < estimated[len(estimated) // 2] < 20 * steps
    shear = [d for k, _, d in events if k == "shear"]
    assert [int(d["chunk"]) for d in shear] == [1, 2, 3] and {int(d["n_chunks"]) for d in shear} == {3}
    assert [d["fraction"] for d in shear][:2] == pytest.approx([1 / 3, 2 / 3], abs=0.01)


def test_the_run_in_a_notebook(notebook_run):
    out, _, _, _ = notebook_run
    run = lc.Run.open(out)
    assert run.summary["finished"] is True and math.isfinite(run.summary["peak_q_Pa"])
    assert sorted(run.summary) == sorted(run.attrs_of("summary"))  # the keys older code reads
    assert "finished" in repr(run.summary) and "yes" in repr(run.summary)
    html = run._repr_html_()
    assert "status" in html and "finished" in html and "peak q" in html
    assert run.chemistry["diagnostics"].empty and list(run.chemistry) == []


def test_run_analyze_is_liggchem_analyze_of_its_snapshots(notebook_run, tmp_path):
    """``run.analyze()`` gives what ``liggchem analyze --run`` writes, and every column has a unit."""
    from liggchem.analysis import column_units

    out, _, _, _ = notebook_run
    result = lc.Run.open(out).analyze()
    assert len(result.summary) == len(list((out / "dumps").glob("atoms.*.dump"))) == 3
    assert (result.summary["Z"] > 2.5).all()
    cli = subprocess.run([sys.executable, "-m", "liggchem", "analyze", "--run", str(out), "--out", str(tmp_path),
                          "--format", "csv"], capture_output=True, text=True, timeout=300,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert cli.returncode == 0, cli.stderr
    written = pd.read_csv(tmp_path / "summary.csv")
    numeric = [c for c in written if c != "notes"]
    pd.testing.assert_frame_equal(written[numeric], result.summary[numeric].reset_index(drop=True),
                                  check_dtype=False, rtol=1e-8)
    for name in ("summary", "contacts", "grains", "force_pdf"):
        table = result.summary if name == "summary" else result.table(name)
        assert len(table.columns) and None not in column_units(table).values(), (name, column_units(table))
    assert lc.analyze_run(out).summary["n_contacts"].tolist() == result.summary["n_contacts"].tolist()


def test_run_to_xarray(notebook_run):
    pytest.importorskip("xarray", reason="xarray is an optional dependency (pip install 'liggchem[xarray]')")
    out, _, _, _ = notebook_run
    run = lc.Run.open(out)
    ds = run.to_xarray()
    assert ds.sizes["step"] == len(run.macro) and ds["q_Pa"].attrs["units"] == "Pa"
    assert float(ds["q_Pa"].max()) == pytest.approx(run.macro["q_Pa"].max())
    assert run.to_xarray("consolidation").sizes["step"] == len(run.consolidation)
