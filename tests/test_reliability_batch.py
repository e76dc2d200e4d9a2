"""Issue 28 item 2: sweeps and batches under faults. A failed run is reported and the others run;
SIGTERM/SIGHUP/Ctrl-C reaching the batch reaches every running run (each ends interrupted); the
summary lists finished / failed / interrupted / not run; a rerun runs only what is missing
(finished runs kept, unfinished ones resumed from their checkpoint, or set aside and run afresh)."""

import io
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import h5py
import pytest

from conftest import needs_liggghts, small_scene_overrides

from liggchem.hpc import batch
from liggchem.hpc.batch import BatchError, Task
from liggchem.pipeline import signals

CHILD = """
import signal, sys, time
from pathlib import Path
what, out = sys.argv[1], Path(sys.argv[2])
def stop(signum, frame):
    (out.parent / (out.name + ".got")).write_text(signal.Signals(signum).name)
    sys.exit(128 + signum)
signal.signal(signal.SIGTERM, stop)
signal.signal(signal.SIGHUP, stop)
(out.parent / (out.name + ".ready")).write_text("")
if what == "fail":
    print("liggchem: error: LIGGGHTS failed in shear chunk 2: Lost atoms", file=sys.stderr)
    sys.exit(3)
time.sleep(0.3 if what == "ok" else 30)
out.mkdir()
"""


@pytest.fixture
def fake(monkeypatch, tmp_path):
    """Tasks whose 'run' is a small script: the scene names what it does (ok, fail, slow)."""
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    monkeypatch.setattr(batch, "_command", lambda task, what: [sys.executable, str(script), task.scene,
                                                               str(task.run_dir)])
    monkeypatch.setattr(batch, "plan", lambda tasks: {t.run_dir: "done" if t.scene == "done" else "run"
                                                      for t in tasks})
    return lambda *whats: [Task(f"point {k}", w, tmp_path / f"p{k}") for k, w in enumerate(whats)]


def signal_when_ready(tasks, signum, timeout: float = 30.0) -> threading.Thread:
    """Send ``signum`` to this process once every task of ``tasks`` has its handlers set (its ``.ready``
    file; a fixed delay loses the race on a loaded machine, where a child's start-up takes longer)."""
    ready = [task.run_dir.with_name(task.run_dir.name + ".ready") for task in tasks]
    for r in ready:  # an earlier batch's runs in the same directories (run_in_waves twice)
        r.unlink(missing_ok=True)

    def go():
        end = time.monotonic() + timeout
        while not all(r.exists() for r in ready) and time.monotonic() < end:
            time.sleep(0.02)
        os.kill(os.getpid(), signum)

    thread = threading.Thread(target=go, daemon=True)
    thread.start()
    return thread


def test_a_failed_run_is_reported_and_the_others_run(fake):
    log = io.StringIO()
    tasks = fake("ok", "fail", "ok", "done")
    with pytest.raises(BatchError) as info:
        batch.run_many(tasks, jobs=1, log=log)
    states = [o.state for o in info.value.outcomes]
    assert states == ["finished", "failed", "finished", "finished before"]
    assert tasks[2].run_dir.is_dir()  # the run after the failed one ran
    assert "1 of 4 runs failed" in str(info.value) and "point 1" in str(info.value) and "Lost atoms" in str(info.value)
    text = log.getvalue()
    assert "2 finished, 1 finished before, 1 failed" in text and "point 1: failed: liggchem: error: LIGGGHTS" in text
    assert "run the same command again" in text


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP])
def test_a_signal_to_the_batch_reaches_every_running_run(fake, signum):
    log = io.StringIO()
    tasks = fake("slow", "slow", "ok", "ok")
    signal_when_ready(tasks[:2], signum)
    t0 = time.monotonic()
    with pytest.raises(signals.Terminated) as info:
        with signals.termination_as_interrupt():
            batch.run_many(tasks, jobs=2, log=log)
    assert time.monotonic() - t0 < 15  # the slow runs did not go on to their end
    states = [o.state for o in info.value.outcomes]
    assert states == ["interrupted", "interrupted", "not run", "not run"], log.getvalue()
    for task in tasks[:2]:
        got = task.run_dir.with_name(task.run_dir.name + ".got")
        assert got.read_text() == signal.Signals(signum).name
    assert not tasks[2].run_dir.exists() and "2 interrupted, 2 not run" in log.getvalue()


def test_waves_go_on_after_a_failure_and_stop_on_a_signal(fake):
    tasks = fake("fail", "ok", "ok")
    with pytest.raises(BatchError) as info:
        batch.run_in_waves(tasks, ["a", "a", "b"], jobs=1, log=None)
    assert sorted(o.state for o in info.value.outcomes) == ["failed", "finished", "finished"]
    tasks = fake("slow", "ok", "ok")
    signal_when_ready(tasks[:1], signal.SIGTERM)
    with pytest.raises(signals.Terminated) as info:
        with signals.termination_as_interrupt():
            batch.run_in_waves(tasks, ["a", "a", "b"], jobs=1, log=None)
    assert [o.state for o in info.value.outcomes] == ["interrupted", "not run", "not run"]


def unfinished(d: Path, checkpoint: bool, scene: str = 'name = "x"\n'):
    d.mkdir()
    (d / "scene.toml").write_text(scene)
    (d / "macro.csv").write_text("step\n")
    if checkpoint:
        (d / "checkpoint.json").write_text("{}")


def test_a_rerun_plans_only_what_is_missing(tmp_path, monkeypatch):
    monkeypatch.setattr(batch, "_resumable", lambda d: (d / "checkpoint.json").exists())
    monkeypatch.setattr(batch, "finished", lambda d: (d / "FINISHED").exists())
    monkeypatch.setattr(batch, "scene_difference", lambda task: None)
    a, b, c, e = (tmp_path / n for n in "abce")
    a.mkdir()
    (a / "FINISHED").write_text("")
    unfinished(b, checkpoint=True)
    unfinished(c, checkpoint=False)
    e.mkdir()
    (e / ".liggchem.lock").write_text("")  # a lock file alone: nothing was written
    tasks = [Task(n, "default", d) for n, d in zip("abcef", (a, b, c, e, tmp_path / "f"))]
    assert batch.plan(tasks) == {a: "done", b: "resume", c: "afresh", e: "run", tmp_path / "f": "run"}
    assert batch._command(tasks[1], "resume")[-3:] == ["--resume", str(b), "--quiet"]
    aside = batch._set_aside(c)
    assert aside.name == "c.attempt-1" and (aside / "macro.csv").exists() and not c.exists()


def test_an_unfinished_run_of_another_scene_is_refused(tmp_path):
    d = tmp_path / "p"
    unfinished(d, checkpoint=True, scene='name = "other"\n')
    with pytest.raises(batch.OutputError, match="unfinished run of another scene.*name"):
        batch.plan([Task("p", "default", d)])


def test_a_run_still_working_is_never_set_aside(tmp_path):
    from liggchem.driver import lock_run_dir

    d = tmp_path / "p"
    unfinished(d, checkpoint=False)
    with lock_run_dir(d, "owner"):  # flock: a second open file of the same process is refused as well
        with pytest.raises(batch.OutputError, match="in use by another liggchem process"):
            batch._set_aside(d)
    assert d.is_dir() and (d / "macro.csv").exists()


# -- a real sweep ------------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.engine
@needs_liggghts
def test_a_sweep_under_sigterm_then_rerun_resumes_only_what_is_missing(tmp_path):
    sweep = tmp_path / "sweep.toml"
    sets = dict(o.split("=", 1) for o in small_scene_overrides(n=100, strain=0.01))
    sets.update({"shear.chunk_steps": "300", "output.checkpoint_every": "1"})
    lines = {}
    for key, value in sets.items():
        section, name = key.split(".")
        lines.setdefault(section, []).append(f"{name} = {value}")
    text = 'name = "swept"\n' + "".join(f"[{s}]\n" + "\n".join(v) + "\n" for s, v in lines.items())
    sweep.write_text(text + '[sweep]\n"cell.seed" = [1, 2]\n')
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])}
    cmd = [sys.executable, "-m", "liggchem", "run", str(sweep), "--out", str(out), "--jobs", "1"]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:  # the running point past its first checkpoint
        if (out / "point-000" / "checkpoint.json").exists():
            break
        time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    err = proc.communicate(timeout=120)[1]
    assert proc.returncode == 143, err
    statuses = {}
    for k in range(2):
        path = out / f"point-{k:03d}" / "results.h5"
        statuses[k] = h5py.File(path).attrs["status"] if path.exists() else None
    assert statuses == {0: "interrupted", 1: None}, (statuses, err)
    assert "1 interrupted, 1 not run" in err and "run the same command again" in err, err
    rerun = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    for k in range(2):
        with h5py.File(out / f"point-{k:03d}" / "results.h5") as f:
            assert f.attrs["status"] == "finished"
    assert list((out / "point-000").glob("log.resume-*"))  # resumed from its checkpoint, not run again
    assert not list((out / "point-001").glob("log.resume-*")) and "2 finished" in rerun.stderr
