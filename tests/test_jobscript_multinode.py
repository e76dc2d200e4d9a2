"""Multi-node job scripts (issue 30, item 4): ``liggchem jobscript --nodes K --tasks-per-node P --mpi TYPE``.

There is no Slurm or PBS here, so the scripts are checked as a user would see them (directives,
the launch line in job.sh and in the point files, ``bash -n``), then run by bash under a fake
multi-node allocation: the SLURM_* variables a 2-node allocation sets, and fake ``srun``,
``scontrol`` and ``mpirun`` first on PATH that record their arguments. One test lets the fake
srun drop its options and exec the rest, so a real small LIGGGHTS run happens through the
script's launch line; the others stop after recording and start no engine.
"""

import os
import shlex
import stat
import subprocess
import sys

import pytest

from conftest import needs_liggghts
from liggchem.cli import main
from liggchem.errors import InputError
from liggchem.hpc.jobscript import JobOptions, write
from liggchem.hpc.sweep import expand
from liggchem.scene import load, read_raw

SCENE = """
name = "multinode"
[cell]
n_grains = 80
[consolidation]
check_every = 1000
rest_ratio = 1e-3
[shear]
axial_strain_end = 0.002
chunk_steps = 500
[output]
plots = false
"""

# srun's options that take a separate value (the fake drops them with it); everything else
# before the program is a flag or --opt=value
FAKE_SRUN = r"""#!/bin/sh
# fake srun: record the arguments, drop srun's options, run the program here (one process)
printf '%s\n' "$@" > "$FAKE_LOG/srun.argv"
printf '%s\n' "${SLURM_JOB_NUM_NODES:-}" "${SLURM_NTASKS:-}" > "$FAKE_LOG/srun.env"
[ "${FAKE_EXEC:-0}" = 1 ] || exit 7
while [ $# -gt 0 ]; do
    case "$1" in
        -n|-N|-c|-i|-o|-e|--mpi|--input|--ntasks|--nodes) shift 2 ;;
        -*) shift ;;
        *) break ;;
    esac
done
exec "$@"
"""
FAKE_RECORDER = r"""#!/bin/sh
# fake {name}: record the arguments and stop
printf '%s\n' "$@" > "$FAKE_LOG/{name}.argv"
exit 7
"""


@pytest.fixture()
def points(tmp_path):
    (tmp_path / "s.toml").write_text(SCENE)
    return expand(read_raw(tmp_path / "s.toml")[0])


@pytest.fixture()
def fake(tmp_path):
    """A bin directory with fake srun, scontrol and mpirun, and the environment that puts it first
    on PATH (no SLURM_* or PBS_* of the machine's own)."""
    bin_dir, log = tmp_path / "bin", tmp_path / "log"
    bin_dir.mkdir()
    log.mkdir()
    for name, text in (("srun", FAKE_SRUN), ("scontrol", FAKE_RECORDER.format(name="scontrol")),
                       ("mpirun", FAKE_RECORDER.format(name="mpirun"))):
        (bin_dir / name).write_text(text)
        (bin_dir / name).chmod(stat.S_IRWXU)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("SLURM_", "PBS_"))}
    env.update(PATH=f"{bin_dir}{os.pathsep}{env.get('PATH', '')}", FAKE_LOG=str(log))
    return env, log


def slurm_allocation(env, job, nodes, tasks):
    """What Slurm sets in the batch shell of a job of ``tasks`` tasks on ``nodes`` nodes."""
    return dict(env, SLURM_JOB_ID="4242", SLURM_JOB_NUM_NODES=str(nodes), SLURM_NNODES=str(nodes),
                SLURM_NTASKS=str(tasks), SLURM_NPROCS=str(tasks), SLURM_SUBMIT_DIR=str(job),
                SLURM_JOB_NODELIST=f"node[01-{nodes:02d}]", SLURM_NODEID="0", SLURM_RESTART_COUNT="0")


def lines_of(text, prefixes):
    return [line for line in text.splitlines() if line.startswith(prefixes)]


@pytest.mark.parametrize("opts,layout,engine", [
    (JobOptions("slurm", tasks=8), ["#SBATCH --ntasks=8"], ["srun", "--input=0", "-n", "8", "liggghts"]),
    (JobOptions("slurm", tasks=8, mpi="pmi2"), ["#SBATCH --ntasks=8"],
     ["srun", "--mpi=pmi2", "--input=0", "-n", "8", "liggghts"]),
    (JobOptions("slurm", tasks=64, nodes=2, mpi="pmix"), ["#SBATCH --nodes=2", "#SBATCH --ntasks=64"],
     ["srun", "--mpi=pmix", "--input=0", "-n", "64", "liggghts"]),
    (JobOptions("slurm", tasks=96, nodes=3, tasks_per_node=32),
     ["#SBATCH --nodes=3", "#SBATCH --ntasks=96", "#SBATCH --ntasks-per-node=32"],
     ["srun", "--input=0", "-n", "96", "liggghts"]),
    (JobOptions("slurm", tasks=7, nodes=2), ["#SBATCH --nodes=2", "#SBATCH --ntasks=7"],
     ["srun", "--input=0", "-n", "7", "liggghts"]),  # Slurm spreads an uneven count itself
    (JobOptions("pbs", tasks=8), ["#PBS -l select=1:ncpus=8:mpiprocs=8"], ["mpirun", "-np", "8", "liggghts"]),
    (JobOptions("pbs", tasks=12, nodes=3), ["#PBS -l select=3:ncpus=4:mpiprocs=4", "#PBS -l place=scatter"],
     ["sh", "-c", 'exec mpirun -np 12 --hostfile "${PBS_NODEFILE:?is set by PBS in a job}" liggghts "$@"',
      "liggghts"]),
])
def test_directives_and_launch_line(points, tmp_path, opts, layout, engine):
    script = write(points, opts, tmp_path / "job")
    text = script.read_text()
    assert subprocess.run(["bash", "-n", str(script)]).returncode == 0
    if opts.scheduler == "slurm":
        assert lines_of(text, ("#SBATCH --nodes", "#SBATCH --ntasks")) == layout
    else:
        assert lines_of(text, ("#PBS -l select", "#PBS -l place")) == layout
    # the launch line as job.sh shows it, and as the co-driver will run it (the point's [engine])
    assert lines_of(text, "# LIGGGHTS launch: ") == [f"# LIGGGHTS launch: {shlex.join(engine)}"]
    scene = load(tmp_path / "job" / "point-000.toml")
    assert scene.engine.command == engine and scene.engine.np == 1
    # the co-driver itself is never put under the launcher: it is the batch shell's child
    assert 'cmd=(python3 -m liggchem run "$point.toml" --out "$out" --quiet)' in text
    commands = [line for line in text.splitlines() if not line.lstrip().startswith("#")]
    assert not [line for line in commands if line.split()[:1] in (["srun"], ["mpirun"], ["exec"])]


def test_pbs_launch_reads_the_node_file_when_it_runs(points, tmp_path, fake):
    """The multi-node PBS command, run as the co-driver runs it (argv + ``-log PATH``): mpirun gets
    the job's node file; without one it is not started and the shell says why."""
    env, log = fake
    write(points, JobOptions("pbs", tasks=4, nodes=2), tmp_path / "job")
    command = load(tmp_path / "job" / "point-000.toml").engine.command
    nodefile = tmp_path / "nodes"
    nodefile.write_text("node01\nnode01\nnode02\nnode02\n")
    proc = subprocess.run([*command, "-log", "log.liggghts"], env=dict(env, PBS_NODEFILE=str(nodefile)),
                          capture_output=True, text=True, timeout=30)
    assert proc.returncode == 7  # the fake mpirun's
    assert (log / "mpirun.argv").read_text().splitlines() == [
        "-np", "4", "--hostfile", str(nodefile), "liggghts", "-log", "log.liggghts"]
    (log / "mpirun.argv").unlink()
    proc = subprocess.run([*command, "-log", "none"], env=env, capture_output=True, text=True, timeout=30)
    assert proc.returncode != 0 and "PBS_NODEFILE" in proc.stderr and "set by PBS" in proc.stderr
    assert not (log / "mpirun.argv").exists()


def test_script_refuses_an_allocation_smaller_than_its_launch(points, tmp_path, fake):
    """``sbatch --ntasks=2 job.sh`` overrides the script's 8: it says so and starts nothing."""
    env, log = fake
    job = tmp_path / "job"
    script = write(points, JobOptions("slurm", tasks=8, nodes=2, mpi="pmix"), job)
    proc = subprocess.run(["bash", str(script)], env=slurm_allocation(env, job, 2, 2), capture_output=True,
                          text=True, timeout=30)
    assert proc.returncode == 1
    assert proc.stderr.strip() == ("liggchem job: the allocation has 2 task(s); the engine is launched on 8 "
                                   "(srun -n 8): submit job.sh without overriding --ntasks or --nodes")
    assert not (job / "runs").exists() and not list(log.iterdir())


def test_dry_run_hands_the_engine_launch_to_srun(points, tmp_path, fake):
    """The co-driver, started by the script in a fake 2-node allocation, launches the engine as
    ``srun --mpi=pmix --input=0 -n 4 liggghts -log ...`` (the fake stops there: no engine runs)."""
    env, log = fake
    job = tmp_path / "job"
    script = write(points, JobOptions("slurm", tasks=4, nodes=2, tasks_per_node=2, mpi="pmix",
                                      python=sys.executable), job)
    proc = subprocess.run(["bash", str(script)], env=slurm_allocation(env, job, 2, 4), capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 3, proc.stderr  # the engine "exited" before it took a command
    argv = (log / "srun.argv").read_text().splitlines()
    assert argv[:5] == ["--mpi=pmix", "--input=0", "-n", "4", "liggghts"] and argv[5] == "-log", argv
    assert (log / "srun.env").read_text().splitlines() == ["2", "4"]
    assert not (log / "scontrol.argv").exists()  # no checkpoint: nothing to requeue


@pytest.mark.slow
@pytest.mark.engine
@needs_liggghts
def test_dry_run_on_two_fake_nodes_runs_the_point(points, tmp_path, fake):
    """The whole script in a fake 2-node allocation, the fake srun exec'ing what it was given: the
    point runs to the end through ``srun --mpi=pmix --input=0 -n 4 liggghts`` and is not requeued."""
    env, log = fake
    job = tmp_path / "job"
    script = write(points, JobOptions("slurm", tasks=4, nodes=2, mpi="pmix", python=sys.executable), job)
    proc = subprocess.run(["bash", str(script)], env=dict(slurm_allocation(env, job, 2, 4), FAKE_EXEC="1"),
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    argv = (log / "srun.argv").read_text().splitlines()
    assert argv[:5] == ["--mpi=pmix", "--input=0", "-n", "4", "liggghts"], argv
    assert argv[5] == "-log" and argv[6].endswith("log.liggghts"), argv
    import liggchem as lc

    run = lc.Run.open(job / "runs" / "point-000")
    assert run.status == "finished"
    assert len(run.macro) > 1 and run.macro["eps_axial"].abs().max() > 0.0015
    assert not (log / "scontrol.argv").exists()
    # run again, as a requeued job would be: the finished point is left alone, no engine starts
    (log / "srun.argv").unlink()
    again = subprocess.run(["bash", str(script)], env=dict(slurm_allocation(env, job, 2, 4), FAKE_EXEC="1"),
                           capture_output=True, text=True, timeout=120)
    assert again.returncode == 0 and "already finished" in again.stdout, again.stderr
    assert not (log / "srun.argv").exists()


@pytest.mark.parametrize("kwargs,field", [
    ({"scheduler": "slurm", "tasks": 4, "nodes": 0}, "--nodes"),
    ({"scheduler": "slurm", "tasks": 4, "nodes": True}, "--nodes"),
    ({"scheduler": "slurm", "tasks": 4, "nodes": 2.0}, "--nodes"),
    ({"scheduler": "slurm", "tasks": 2, "nodes": 3}, "--nodes"),
    ({"scheduler": "slurm", "tasks": 200_000, "nodes": 100_001}, "--nodes"),
    ({"scheduler": "slurm", "tasks": 4, "tasks_per_node": 0}, "--tasks-per-node"),
    ({"scheduler": "slurm", "tasks": 4, "tasks_per_node": "2"}, "--tasks-per-node"),
    ({"scheduler": "slurm", "tasks": 5, "nodes": 2, "tasks_per_node": 2}, "--tasks-per-node"),
    ({"scheduler": "pbs", "tasks": 8, "nodes": 1, "tasks_per_node": 4}, "--tasks-per-node"),
    ({"scheduler": "pbs", "tasks": 10, "nodes": 3}, "--tasks"),
    ({"scheduler": "slurm", "tasks": 4, "mpi": "pm ix"}, "--mpi"),
    ({"scheduler": "slurm", "tasks": 4, "mpi": "pmix\n#SBATCH --mem=1T"}, "--mpi"),
    ({"scheduler": "slurm", "tasks": 4, "mpi": ""}, "--mpi"),
    ({"scheduler": "slurm", "tasks": 4, "mpi": "x" * 33}, "--mpi"),
    ({"scheduler": "pbs", "tasks": 4, "mpi": "pmix"}, "--mpi"),
    ({"scheduler": "slurm", "tasks": 4, "mpi": "pmix", "launch": "srun -n 4 liggghts"}, "--mpi"),
])
def test_bad_layout_options(points, tmp_path, kwargs, field):
    with pytest.raises(InputError, match=f"^{field} = .*: expected [^\n]+$"):
        write(points, JobOptions(**kwargs), tmp_path / "j")
    assert not (tmp_path / "j").exists()  # refused before anything was written


@pytest.mark.parametrize("args,field", [
    (["--nodes", "0"], "--nodes"),
    (["--nodes", "3", "--tasks", "2"], "--nodes"),
    (["--nodes", "2"], "--nodes"),  # --tasks left out and no --tasks-per-node: one rank for two nodes
    (["--nodes", "2", "--tasks-per-node", "3", "--tasks", "5"], "--tasks-per-node"),
    (["--tasks-per-node", "0"], "--tasks-per-node"),
    (["--tasks", "4", "--mpi", "pmix;rm"], "--mpi"),
])
def test_cli_refuses_in_one_line(points, tmp_path, capsys, args, field):
    (tmp_path / "s.toml").write_text(SCENE)
    rc = main(["jobscript", str(tmp_path / "s.toml"), "--scheduler", "slurm", "--dir", str(tmp_path / "j"), *args])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and err.startswith(f"liggchem: error: {field} = "), err
    assert not (tmp_path / "j").exists()


def test_cli_derives_tasks_and_refuses_from_the_shell(tmp_path, capsys):
    (tmp_path / "s.toml").write_text(SCENE)
    rc = main(["jobscript", str(tmp_path / "s.toml"), "--scheduler", "slurm", "--dir", str(tmp_path / "j"),
               "--nodes", "2", "--tasks-per-node", "4", "--mpi", "pmi2"])
    assert rc == 0, capsys.readouterr().err
    text = (tmp_path / "j" / "job.sh").read_text()
    assert lines_of(text, ("#SBATCH --nodes", "#SBATCH --ntasks")) == [
        "#SBATCH --nodes=2", "#SBATCH --ntasks=8", "#SBATCH --ntasks-per-node=4"]
    assert "# LIGGGHTS launch: srun --mpi=pmi2 --input=0 -n 8 liggghts" in text
    # the same refusal from a shell: one line, exit 2, no job directory
    proc = subprocess.run([sys.executable, "-m", "liggchem", "jobscript", str(tmp_path / "s.toml"),
                           "--scheduler", "pbs", "--dir", str(tmp_path / "k"), "--nodes", "0"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert proc.stderr.startswith("liggchem: error: --nodes = 0: expected an integer from 1 to 100000")
    assert not (tmp_path / "k").exists()
