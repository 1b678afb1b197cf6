"""mjquad sweep on a real Dask cluster: a scheduler and two workers, each its own process on 127.0.0.1.

The rows equal the local executor's bit for bit; a worker killed mid-sweep has its batch rerun on
the other, and every row arrives exactly once.
"""

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from mjquad.sweep import grid, runner, table

distributed = pytest.importorskip("distributed")

ROOT = Path(__file__).resolve().parents[1]
# 12 runs of thesis-f with random delays: the seed changes every run's numbers
SWEEP = """
base = "thesis-f"
[set]
duration = 2.0
"network.delay.model" = "random"
"network.delay.bound" = 0.1
[grid]
"network.delay.tau" = [0.3, 0.5, 0.7]
seed = { range = [0, 4] }
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Cluster:
    """``dask scheduler`` and two ``dask worker`` processes (one thread each, no nanny, so a
    killed worker stays dead); every process is killed on exit."""

    def __init__(self, tmp: Path):
        self.port = _free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs = tmp
        self._start("scheduler", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", str(self.port),
                    "--dashboard-address", ":0")
        for name in ("wA", "wB"):
            self._start(name, "distributed.cli.dask_worker", self.address, "--nthreads", "1", "--no-nanny",
                        "--name", name, "--host", "127.0.0.1", "--dashboard-address", ":0", "--memory-limit", "0")
        self.client = distributed.Client(self.address, timeout="60s", set_as_default=False)
        self.client.wait_for_workers(2, timeout=120)

    def _start(self, name: str, module: str, *args: str) -> None:
        log = open(self.logs / f"{name}.log", "w")
        self.procs[name] = subprocess.Popen([sys.executable, "-m", module, *args], cwd=ROOT, stdout=log,
                                            stderr=subprocess.STDOUT)

    def worker_address(self, name: str) -> str:
        return next(a for a, w in self.client.scheduler_info()["workers"].items() if w["name"] == name)

    def close(self) -> None:
        try:
            self.client.close(timeout=10)
        finally:
            for p in self.procs.values():
                p.kill()
            for p in self.procs.values():
                p.wait(30)


@pytest.fixture
def cluster(tmp_path):
    c = Cluster(tmp_path)
    try:
        yield c
    finally:
        c.close()


@pytest.fixture(scope="module")
def local_rows(tmp_path_factory):
    """The 12 rows of the local executor (two spawned processes), by scenario hash."""
    d = tmp_path_factory.mktemp("local")
    s = grid.from_dict(__import__("tomllib").loads(SWEEP))
    rows = pq.read_table(runner.run(s, d / "out", workers=2).table).to_pylist()
    assert len(rows) == 12 and {r["status"] for r in rows} == {"completed"}
    return {r["scenario_hash"]: r for r in rows}


def _deterministic(row: dict) -> dict:
    return {k: row[k] for k in ("index", "network.delay.tau", *table.DETERMINISTIC)}


@pytest.mark.slow  # about 25 s with the cluster's start (on 2 shared cores)
def test_dask_rows_equal_the_local_executors_bit_for_bit(cluster, local_rows, tmp_path):
    s = grid.from_dict(__import__("tomllib").loads(SWEEP))
    out = runner.run(s, tmp_path / "dask", scheduler=cluster.address)
    assert (out.ran, out.statuses) == (12, {"completed": 12})
    rows = pq.read_table(out.table).to_pylist()
    assert [r["index"] for r in rows] == list(range(12))
    for r in rows:
        assert _deterministic(r) == _deterministic(local_rows[r["scenario_hash"]])  # floats compared with ==
    assert len({r["final_error"] for r in rows}) == 12  # every run different: the comparison can fail
    # both workers ran batches (each counts the tasks it executed)
    executed = cluster.client.run(lambda dask_worker: dask_worker.state.executed_count)
    assert len(executed) == 2 and all(n >= 1 for n in executed.values()), executed


@pytest.mark.slow  # about 30 s
def test_a_worker_killed_mid_sweep_has_its_batch_rerun_and_every_row_arrives_once(cluster, local_rows, tmp_path):
    sweep_file = tmp_path / "s.toml"
    sweep_file.write_text(SWEEP)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "mjquad", "sweep", str(sweep_file), "--out", str(out),
                             "--scheduler", cluster.address], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    victim = cluster.worker_address("wA")
    try:
        deadline = time.monotonic() + 180
        while True:  # wait until wA is running a batch; kill it there
            busy = cluster.client.processing().get(victim, ())
            if busy:
                break
            assert proc.poll() is None and time.monotonic() < deadline, "wA never ran a batch"
            time.sleep(0.01)
        cluster.procs["wA"].send_signal(signal.SIGKILL)
        cluster.procs["wA"].wait(30)
        killed_batches = {key.split("-")[2] for key in busy}  # mjquad-sweep-<hash12>-<uuid>: its first run
        assert proc.poll() is None, "the sweep ended before the kill: nothing was tested"
        stdout, stderr = proc.communicate(timeout=180)
    finally:
        proc.kill()
    assert proc.returncode == 0, stderr
    rows = pq.read_table(out / table.TABLE).to_pylist()
    hashes = [r["scenario_hash"] for r in rows]
    assert len(rows) == 12 and len(set(hashes)) == 12 and set(hashes) == set(local_rows)
    assert {r["status"] for r in rows} == {"completed"}
    assert killed_batches and all(any(h.startswith(k) for h in hashes) for k in killed_batches)  # rerun on wB
    for r in rows:
        assert _deterministic(r) == _deterministic(local_rows[r["scenario_hash"]])
    assert "ran 12 (12 completed)" in stdout
