"""Issue 28 item 1: a run directory has one owner. A second `run --out` or a `--resume` of a
directory another process works in is refused in one line naming the owner (pid, host), before
anything is written or cut, and nothing the owner wrote is removed."""

import hashlib
import json
import os
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from conftest import needs_liggghts, small_scene_overrides

from liggchem import checkpoints as ckpt
from liggchem import cli
from liggchem import driver
from liggchem.errors import OutputError

HOLD = textwrap.dedent("""
    import fcntl, os, sys
    fd = os.open(os.path.join(sys.argv[1], ".liggchem.lock"), os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)
    os.write(fd, b"pid %d on host elsewhere, since then" % os.getpid())
    print("held", flush=True)
    sys.stdin.read()  # until the test closes our input
""")
"""Another process owning a run directory: a bare flock on its lock file (no liggchem import: fast)."""


class Owner:
    def __init__(self, path: Path):
        path.mkdir(exist_ok=True)
        self.proc = subprocess.Popen([sys.executable, "-c", HOLD, str(path)], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True)
        assert self.proc.stdout.readline().strip() == "held"

    def end(self):
        self.proc.stdin.close()
        self.proc.wait(10)


def _digest(directory: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(directory.rglob("*")) if p.is_file()}


def test_a_second_run_into_a_directory_being_written_is_refused_naming_the_owner(tmp_path, capsys):
    out = tmp_path / "D"
    path, lock = driver.prepare_run_dir(out)  # the owner (two opens of one file conflict in one process too)
    with lock:
        (out / "macro.csv").write_text("the owner's rows\n")
        before = _digest(out)
        code = cli.main(["run", "--out", str(out), "--set", "cell.n_grains=60", "--quiet"])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1, err
        assert f"pid {os.getpid()} on host {socket.gethostname()}, since " in err and str(out) in err
        assert _digest(out) == before  # the owner's files are all there, its lock file unchanged


def test_a_second_run_is_refused_while_the_owner_has_written_nothing_but_its_lock(tmp_path):
    out = tmp_path / "D"
    owner = Owner(out)
    try:
        with pytest.raises(OutputError, match=f"in use by another liggchem process \\(pid {owner.proc.pid} on host "
                                              "elsewhere"):
            driver.prepare_run_dir(out)
        assert [p.name for p in out.iterdir()] == [driver.LOCK]
    finally:
        owner.end()


def test_an_owner_that_has_not_yet_said_who_it_is_is_still_refused(tmp_path):
    out = tmp_path / "D"
    out.mkdir()
    lock = driver.lock_run_dir(out, "x")  # locked, owner not written yet
    with lock, pytest.raises(OutputError, match="pid and host not yet written"):
        driver.prepare_run_dir(out)


def _resumable(run_dir: Path) -> None:
    """A run directory with a checkpoint (what a resume checks before it locks)."""
    run_dir.mkdir()
    restart, state = ckpt.names(5)
    for name in (restart, state):
        (run_dir / name).parent.mkdir(exist_ok=True)
        (run_dir / name).write_bytes(b"x")
    (run_dir / ckpt.MANIFEST).write_text(json.dumps(dict(index=5, step=5000, restart=restart, state=state,
                                                         written_utc="", liggchem_version="")))
    (run_dir / "macro.csv").write_text("rows past the checkpoint\n" * 10)
    (run_dir / "shear_samples.txt").write_text("samples\n" * 10)


def test_a_resume_of_a_run_still_going_is_refused_before_anything_is_cut(tmp_path, capsys):
    run_dir = tmp_path / "run"
    _resumable(run_dir)
    owner = Owner(run_dir)
    try:
        before = _digest(run_dir)
        code = cli.main(["run", "--resume", str(run_dir), "--quiet"])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1 and f"pid {owner.proc.pid}" in err, err
        assert err.startswith(f"liggchem: error: --resume {run_dir}: it is in use by another liggchem process")
        assert _digest(run_dir) == before
    finally:
        owner.end()


def test_the_lock_of_a_process_that_died_does_not_block(tmp_path):
    out = tmp_path / "D"
    owner = Owner(out)
    owner.proc.kill()  # kill -9: the system releases its flock; its lock file stays
    owner.proc.wait(10)
    path, lock = driver.prepare_run_dir(out)
    with lock:
        assert (out / driver.LOCK).read_text().startswith(f"pid {os.getpid()} on host ")


def test_a_finished_run_keeps_its_lock_file_and_refuses_a_new_run_unchanged(tmp_path):
    out = tmp_path / "D"
    path, lock = driver.prepare_run_dir(out)  # a run that came and went
    (out / "results.h5").write_bytes(b"done")
    lock.release()
    before = _digest(out)
    with pytest.raises(OutputError, match="exists and is not empty"):
        driver.prepare_run_dir(out)
    assert _digest(out) == before


def test_a_directory_without_a_checkpoint_is_refused_with_nothing_written(tmp_path):
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match="no checkpoint"):
        driver.resume(tmp_path / "other")
    assert [p.name for p in (tmp_path / "other").iterdir()] == ["notes.txt"]


def test_the_lock_is_given_up_when_a_run_fails_in_process(tmp_path, monkeypatch):
    from liggchem.errors import SceneError
    from liggchem.pipeline.progress import Progress
    from liggchem.scene import load
    from liggchem.testtypes.monolayer import Monolayer

    def broken(*a, **k):
        raise SceneError("cell.void_ratio", 0.3, "a value the generator can reach")

    monkeypatch.setattr(Monolayer, "generate", broken)
    (tmp_path / "given").mkdir()
    with pytest.raises(SceneError):
        driver.run(load(None, ["cell.n_grains=60", "output.plots=false"]), tmp_path / "given", progress=Progress())
    assert not any((tmp_path / "given").iterdir())  # the lock file too
    path, lock = driver.prepare_run_dir(tmp_path / "given")  # and the lock itself is free
    lock.release()


@pytest.mark.slow
@pytest.mark.engine
@needs_liggghts
def test_two_runs_started_together_into_one_new_directory(tmp_path):
    """The issue's case: both used to exit 2 and the directory was deleted. One runs to its end, the
    other is refused naming it, and the directory holds the finished run."""
    out = tmp_path / "D"
    cmd = [sys.executable, "-m", "liggchem", "run", "--out", str(out), "--quiet",
           *[a for o in small_scene_overrides(n=80, strain=0.002) for a in ("--set", o)]]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    results = [(p.wait(300), p.stderr.read(), p.pid) for p in procs]
    codes = sorted(code for code, _, _ in results)
    assert codes == [0, 2], results
    (_, err, _), = [r for r in results if r[0] == 2]
    (_, _, winner), = [r for r in results if r[0] == 0]
    assert err.count("\n") == 1 and f"pid {winner} on host" in err, err
    from liggchem.rundir import Run

    assert Run.open(out).status == "finished"
