"""Engine test of the MICP re-read on a loose packing (issue 29 item 3, docs/micp.md "Loose packings").

A treatment re-reads the consolidated state into a second engine session and settles it at sigma0
before the shear. A cell consolidated with grain friction 0.5 stands on tangential forces that
the shear friction (0.23) cannot carry. When the settle ran with the shear friction, that cell
collapsed under the consolidation servos: on this 150-grain cell the walls held 30-58 % of sigma0
after the settle (seeds 12345, 22345, 32345, 42345), and 4 % on a 300-grain cell. The settle now
never runs below stage 1's friction and the lower shear friction starts with the shear, as in a
run without the re-read; the settled walls are within 1.3 % of sigma0 and the coordination within
1.5 % of stage 1's end on those seeds.
"""

import re

import numpy as np
import pandas as pd
import pytest

from conftest import needs_liggghts, small_scene_overrides
from liggchem import driver
from liggchem.chemistry.micp.model import NoBondsWarning
from liggchem.liggghts.bonded import LOG
from liggchem.liggghts.protocol import SETTLED
from liggchem.pipeline.progress import Progress
from liggchem.rundir import Run
from liggchem.scene import load

pytestmark = [pytest.mark.engine, pytest.mark.slow, needs_liggghts]

SIGMA0 = 1e5
LOOSE = small_scene_overrides(n=150, strain=0.001) + [
    f"consolidation.stress={SIGMA0:g}", f"shear.confining_stress={SIGMA0:g}", "consolidation.vel_max=0.05",
    "consolidation.friction=0.5", "contact.friction=0.23",
    'chemistry.model="micp"', "micp.chemical_duration=0", "micp.settle_steps=2000", "micp.u_m=0"]
"""The loose MICP cell, untreated (no calcite: the same two sessions, no bonds)."""


@pytest.fixture(scope="module")
def loose(tmp_path_factory, stage1_store):
    out = tmp_path_factory.mktemp("loose_reread") / "run"
    with pytest.warns(NoBondsWarning, match="no calcite"):
        driver.run(load(None, LOOSE), out, progress=Progress(None), stage1_cache=stage1_store)
    return out


def test_loose_cell_keeps_its_confinement_through_the_reread(loose):
    stage1 = pd.read_csv(loose / "consolidation.csv").iloc[-1]
    log = (loose / LOG).read_text()
    settled = [line.split() for line in log.splitlines() if line.startswith(SETTLED + " ")]
    assert settled, f"no {SETTLED} line in {LOG}"
    walls = np.array([float(v) for v in settled[-1][2:6]])
    # every wall of the settled cell at sigma0 (the old settle: 30-58 % of it on this cell)
    assert np.all(np.abs(walls / SIGMA0 - 1) < 0.03), walls
    start = Run.open(loose).macro.iloc[0]  # the first shear sample: the settled state
    assert abs(start["sigma3_Pa"] / SIGMA0 - 1) < 0.03
    # the contacts and the density of stage 1's end survive (a collapse opens contacts and moves the walls in)
    assert abs(start["coordination"] / stage1["coordination"] - 1) < 0.06, (start["coordination"], stage1["coordination"])
    assert abs(start["porosity"] - stage1["porosity"]) < 2e-3, (start["porosity"], stage1["porosity"])


def test_the_settle_keeps_stage1_friction_and_the_shear_gets_its_own(loose):
    """The grain-grain friction the engine was sent before the settle's run and before the shear's first run."""
    log = (loose / LOG).read_text().splitlines()
    runs = [k for k, line in enumerate(log) if re.match(r"run\s+\d+", line)]
    assert len(runs) >= 2

    def grain_friction(before: int) -> float:
        sent = [line.split() for line in log[:before] if "coefficientFriction" in line and line.startswith("fix")]
        k = sent[-1].index("peratomtypepair") + 1
        n = int(sent[-1][k])
        matrix = np.array([float(v) for v in sent[-1][k + 1:k + 1 + n * n]]).reshape(n, n)
        return float(matrix[1, 1])

    assert grain_friction(runs[0]) == pytest.approx(0.5)  # the settle: stage 1's friction
    assert grain_friction(runs[1]) == pytest.approx(0.23)  # the shear: the scene's shear friction
