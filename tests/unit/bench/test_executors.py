"""Executors of scp-bench (companion.bench.executors): job order, the missing-Ray message,
resuming from a partial results.csv, and the same seed giving the same flights on Ray."""

import argparse
import csv
import importlib.util
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from companion.bench import executors, table
from companion.bench.episode import EpisodeParams, EpisodeResult


def _square(x):
    return x * x


@pytest.mark.parametrize("workers", [1, 2])
def test_results_come_back_in_job_order_and_stream(workers):
    seen = []
    out = executors.run_all(_square, [3, 1, 2], workers=workers, cost=lambda x: x,
                            on_result=lambda i, r: seen.append((i, r)))
    assert out == [9, 1, 4]
    assert sorted(seen) == [(0, 9), (1, 1), (2, 4)]
    with pytest.raises(ValueError, match="executor"):
        executors.run_all(_square, [1], executor="dask")


def _parse(argv):
    parser = argparse.ArgumentParser()
    table.add_arguments(parser)
    return parser.parse_args(argv)


def test_missing_ray_says_how_to_install_it(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ModuleNotFoundError
    with pytest.raises(executors.ExecutorError, match=r"pip install 'scp-companion\[cluster\]'"):
        executors.require("ray")
    (tmp_path / "results.csv").write_text("keep me\n")
    assert table.main(_parse(["--executor", "ray", "--out", str(tmp_path)])) == 2
    assert "scp-companion[cluster]" in capsys.readouterr().err
    assert (tmp_path / "results.csv").read_text() == "keep me\n"  # outputs untouched
    assert table.main(_parse(["--address", "auto", "--out", str(tmp_path)])) == 2
    assert "--address needs --executor ray" in capsys.readouterr().err


def _fake_flight(job):
    """A cheap stand-in for run_job whose numbers follow the job like a real flight's."""
    rng = np.random.default_rng([job.seed, job.trial, len(job.method.name)])
    ft = float(rng.uniform(15.0, 25.0))
    return EpisodeResult(job.world.name, job.method.name, job.trial, job.seed,
                         bool(rng.random() < 0.7), "", ft, 2.0 * ft, 2.0,
                         float(rng.uniform(0.1, 0.5)), float(rng.uniform(5, 30)), 9.0, 12.0, 0,
                         100, 0, 0.2, np.zeros((2, 2)))


def test_resume_flies_only_what_the_partial_csv_lacks(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(table, "run_job", lambda job: calls.append(job) or _fake_flight(job))
    argv = ["--worlds", "forest_a", "forest_b", "--methods", "scp_mppi_k50", "mppi_k50",
            "--trials", "3", "--seed", "5", "--no-figures", "--out", str(tmp_path)]
    assert table.main(_parse(argv)) == 0
    full = (tmp_path / "results.csv").read_text()
    assert len(calls) == 12
    lines = full.splitlines()
    # a run stopped after five flights, the last one cut off mid-write
    (tmp_path / "results.csv").write_text("\n".join(lines[:6]) + "\n" + lines[6][:20])
    calls.clear()
    assert table.main(_parse([*argv, "--resume"])) == 0
    assert len(calls) == 7
    assert (tmp_path / "results.csv").read_text() == full
    assert table.read_csv(tmp_path / "results.csv") == [
        _fake_flight(j).row() for j in table.build_jobs(
            table.resolve_worlds(["forest_a", "forest_b"], 0, 5),
            table.select_methods(table.load_methods(table.DEFAULT_METHODS_FILE),
                                 ["scp_mppi_k50", "mppi_k50"]), 3, 5, EpisodeParams())]


def test_seeded_differences_ignore_wall_time_only():
    a = [{"world": "w", "method": "m", "trial": 0, "seed": 1, "success": True,
          "planner_ms_median": 3.0, "deadline_misses": 0}]
    assert table.seeded_differences(a, [{**a[0], "planner_ms_median": 9.0,
                                         "deadline_misses": 4}]) == []
    (diff,) = table.seeded_differences(a, [{**a[0], "success": False}])
    assert "success" in diff
    assert table.seeded_differences(a, []) == ["different flights: 1 against 0"]


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("ray") is None,
                    reason="ray is not installed (pip install 'scp-companion[cluster]')")
def test_same_seed_same_flights_on_a_local_two_cpu_ray_cluster(tmp_path):
    import ray

    worlds = table.resolve_worlds(["forest_a", "forest_b"], 0, 3)
    methods = table.select_methods(table.load_methods(table.DEFAULT_METHODS_FILE),
                                   ["scp_mppi_k50", "mppi_k50"])
    # 4 s of sim time each (a timeout when not there): every code path, a few seconds of CPU
    jobs = table.build_jobs(worlds, methods, 2, 3, EpisodeParams(timeout_s=4.0))
    pool = table.run_jobs(jobs, 2)
    ray.init(address="local", num_cpus=2, include_dashboard=False,
             runtime_env={"env_vars": dict.fromkeys(executors.THREAD_ENV, "1")})
    try:
        streamed = []
        on_ray = table.run_jobs(jobs, 2, executor="ray", on_result=streamed.append)
        assert len(streamed) == len(jobs)
        for name, results in (("pool", pool), ("ray", on_ray)):
            table.write_csv(tmp_path / f"{name}.csv", [r.row() for r in results])
        assert table.seeded_differences(table.read_csv(tmp_path / "pool.csv"),
                                        table.read_csv(tmp_path / "ray.csv")) == []

        def seeded(path):
            rows = list(csv.DictReader(path.read_text().splitlines()))
            return [{k: v for k, v in r.items() if k not in table.WALL_TIME_COLUMNS}
                    for r in rows]

        assert seeded(tmp_path / "pool.csv") == seeded(tmp_path / "ray.csv")

        marker = tmp_path / "killed"

        def dies_once(x):  # the first attempt loses its worker process, as a lost node does
            if x == 1 and not marker.exists():
                marker.write_text("")
                os._exit(1)
            return x * 10

        assert executors.run_all(dies_once, [0, 1, 2], executor="ray") == [0, 10, 20]
        assert marker.exists()
    finally:
        ray.shutdown()


def _children(pid):
    """The pids whose parent is pid (from /proc)."""
    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.append(int(stat.parent.name))
    return kids


def _alive(pid):
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def sleep_forever(_job):
    """A flight that never ends (for the pool's SIGTERM test)."""
    time.sleep(600)


def die(job):
    """A worker killed mid-flight (the OOM killer, a segfault)."""
    if job == 1:
        os._exit(9)
    return job


def test_a_dead_worker_fails_the_run_instead_of_hanging():
    from concurrent.futures.process import BrokenProcessPool

    with pytest.raises(BrokenProcessPool):
        executors.run_all(die, [0, 1, 2], workers=2)


REPO = Path(__file__).resolve().parents[3]
NEEDS_PROC = pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc to find workers")


def _sigterm_once_two_workers_run(proc, running_s: float) -> str:
    """SIGTERM to proc once its resource tracker and two workers have run running_s; asserts
    it exits 128 + SIGTERM within 20 s and its workers are gone 10 s later; its stderr."""
    try:
        deadline = time.monotonic() + 60.0
        while len(_children(proc.pid)) < 3 and time.monotonic() < deadline:  # tracker + 2
            time.sleep(0.2)
        workers = _children(proc.pid)
        assert len(workers) >= 3, workers
        time.sleep(running_s)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(20) == 128 + signal.SIGTERM
        deadline = time.monotonic() + 10.0
        while any(_alive(p) for p in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not [p for p in workers if _alive(p)]
        return proc.stderr.read().decode()
    finally:
        proc.kill()
        proc.wait()
        proc.stderr.close()


@NEEDS_PROC
def test_sigterm_terminates_the_pool_workers_mid_flight():
    # a ProcessPoolExecutor's shutdown waits for running jobs: forever here
    code = ("import signal; from companion.cli.bench import _exit_on_sigterm; "
            "signal.signal(signal.SIGTERM, _exit_on_sigterm); "
            "from companion.bench import executors; "
            "from tests.unit.bench.test_executors import sleep_forever; "
            "executors.run_all(sleep_forever, [1, 2], workers=2)")
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=REPO, stderr=subprocess.PIPE)
    _sigterm_once_two_workers_run(proc, running_s=1.0)


@NEEDS_PROC
def test_sigterm_stops_the_table_and_its_workers(tmp_path):
    # kill / systemd / a CI timeout send SIGTERM to scp-bench alone: its pool's workers must
    # go with it, not fly their flights on for minutes
    bench = Path(sys.executable).parent / "scp-bench"
    proc = subprocess.Popen([str(bench), "table", "--worlds", "forest_a", "--methods",
                             "scp_mppi_k50", "--trials", "4", "--jobs", "2", "--no-figures",
                             "--out", str(tmp_path)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    stderr = _sigterm_once_two_workers_run(proc, running_s=2.0)  # the workers are flying
    assert "Traceback" not in stderr
