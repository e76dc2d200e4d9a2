"""Strain-based sampling from the start of shear, and the engine's running peak of q.

Deck-level checks need no engine; the engine test runs the default scene at its own size
(400 grains to 3 % axial strain, about 10 s) with the sampling the issue asks for.
"""

import numpy as np
import pandas as pd
import pytest

import liggchem as lc
from conftest import needs_liggghts
from liggchem import macro
from liggchem.liggghts import deck as dk
from liggchem import testtypes
from liggchem.scene import derive, load

SLOW_FIXTURES = ("default_run",)
"""Module fixtures that run the engine for longer than a few seconds: their tests are slow (conftest.py)."""

DENSE = {"output.sample_strain": 2.5e-4, "output.min_samples": 200}


def commands(text):
    return [" ".join(line.split()) for line in text.splitlines() if line.strip() and not line.startswith("#")]


@pytest.mark.parametrize("name, strain, rows", [("default", None, 200), ("paper_biaxial", None, 400),
                                                ("default", 0.005, 200)])
def test_interval_divides_sample_every_and_gives_the_floor(name, strain, rows):
    values = {**DENSE, **({"shear.axial_strain_end": strain} if strain else {})}
    scene = lc.Scene.load(name).with_values(**values)
    d = derive(scene)
    every = dk.shear_sample_every(scene, d)
    assert scene.output.sample_every % every == 0  # the old grid stays sampled
    assert d.shear_steps // every + 1 >= rows  # the start row plus one per interval
    assert every * d.strain_rate * d.timestep <= scene.output.sample_strain
    check = scene.consolidation.check_every
    assert check % dk.consolidation_sample_every(scene, d) == 0  # the last stage-1 sample is the converged state
    assert every % dk.peak_every(every) == 0  # every sample step is a step of the running peak


def test_off_keeps_sample_every():
    scene = load(None, ["output.sample_every=100", "output.sample_strain=0", "output.min_samples=0"])
    assert dk.shear_sample_every(scene, derive(scene)) == 100
    assert dk.consolidation_sample_every(scene, derive(scene)) == 100


def test_decks_carry_the_start_of_shear_and_the_peak():
    scene = lc.Scene.load("default").with_values(**DENSE)
    deck = testtypes.deck(scene)
    every = dk.shear_sample_every(scene, derive(scene))
    shear = commands(deck.files[dk.SHEAR])
    sample = [c for c in shear if c.startswith("fix sample ")]
    assert len(sample) == 1 and sample[0].split()[4] == str(every) and " file shear_samples.txt " in sample[0]
    title = sample[0].split(" title ")[1]
    assert ":start=" + ",".join(f"${{lgc0_{f}}}" for f in dk.SAMPLE_FIELDS) + ":" in title
    assert any(c.startswith("fix lgc_peak all ave/time") for c in shear)
    main = commands(deck.files[dk.MAIN])
    capture = main.index(f"include {dk.SHEAR}")
    assert main[capture - len(dk.SAMPLE_FIELDS):capture] == commands("\n".join(dk.start_capture_commands()))
    assert main[-1].startswith('print "# liggchem-peak') and main[-2] == "unfix sample"


def test_start_state_round_trips_the_engine_format():
    row = [47000, 0.01057514006, 0.00676235929540915, 0.0145469695996944, 1000000.30818307, 999995.950321535,
           999988.448373662, 999998.640220179, 400, 0.00163439480882393]
    lines = dk.start_state_commands(row)
    assert [float(line.split()[-1]) for line in lines] == row
    with pytest.raises(ValueError):
        dk.start_state_commands(row[:3])


def test_summary_prefers_the_engine_peak_over_the_samples():
    table = pd.DataFrame({"eps_axial": [0.0, 0.01, 0.02], "q_Pa": [0.0, 9e5, 8e5], "sigma1_Pa": [1e6, 1.9e6, 1.8e6],
                          "sigma3_Pa": [1e6, 1e6, 1e6], "eps_vol": [0.0, 0.001, 0.0]})
    sampled = macro.summary(table, 1e6)
    assert sampled["peak_source"] == "samples" and sampled["peak_q_Pa"] == 9e5
    engine = macro.summary(table, 1e6, peak={"q": 9.5e5, "s3": 1e6, "eps_axial": 0.012})
    assert engine["peak_source"] == "engine" and engine["eps_axial_at_peak"] == 0.012
    assert engine["friction_angle_deg"] > sampled["friction_angle_deg"]
    # a record below the samples' maximum is not the peak of every step: the samples win
    assert macro.summary(table, 1e6, peak={"q": 8e5, "s3": 1e6, "eps_axial": 0.02})["peak_source"] == "samples"


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("sampling") / "run"
    scene = lc.Scene.load("default").with_values(**DENSE, **{"output.plots": False,  # stage 1 is not the subject:
                                                             "consolidation.rest_ratio": 1e-3,  # a looser rest
                                                             "consolidation.check_every": 1000})
    lc.run(scene, out)
    return out


@pytest.mark.engine
@needs_liggghts
def test_default_scene_samples_from_the_start_of_shear(default_run):
    table = macro.read_macro_csv(default_run / "macro.csv")
    assert len(table) >= 200
    first = table.iloc[0]
    assert abs(first["eps_axial"]) < 1e-9 and first["time_mech_s"] == 0.0 and abs(first["eps_vol"]) < 1e-9
    stage1 = pd.read_csv(default_run / "consolidation.csv")
    last = stage1.iloc[-1]  # the start of shear is the converged stage-1 state, not a first-step reading
    assert first["step"] == last["step"]
    assert first["sigma3_Pa"] == pytest.approx(0.5 * (last["sigma_left_Pa"] + last["sigma_right_Pa"]), rel=1e-9)
    assert abs(first["q_Pa"]) < 0.01 * first["sigma3_Pa"]
    steps = table["step"].to_numpy()
    assert np.all(np.diff(steps) == np.diff(steps)[0])  # evenly spaced across chunk boundaries


@pytest.mark.engine
@needs_liggghts
def test_peak_is_the_engine_record_and_not_below_the_samples(default_run):
    run = lc.Run.open(default_run)
    s = run.summary
    q = run.macro["q_Pa"]
    assert s["peak_source"] == "engine"
    assert s["peak_q_Pa"] >= q.max() * (1 - 1e-9)
    i = int(q.idxmax())
    assert abs(s["eps_axial_at_peak"] - run.macro["eps_axial"].iloc[i]) < 0.002  # near the sampled peak
    assert 0 < s["friction_angle_deg"] < 45
    assert {"peak_q_Pa", "peak_step"} <= set(run.chunks.columns)
