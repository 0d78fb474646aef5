"""`trajgen batch --executor dask` against a Dask LocalCluster on loopback (2 worker processes):
the same job folders and summary as a local -j 1 run, skipping, a killed job process recorded
as a crash, a timeout, a lost worker, and an unreachable or empty scheduler (exit 2)."""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from trajgen.batch import read_manifest, run_batch
from trajgen.cli import cli

from .conftest import long_path
from .test_batch import ROUGHING, STABLE, _alive, _cells, _job_files, _manifest, _path, _summary

distributed = pytest.importorskip("distributed")
# the scheduler's HTTP endpoint (health, metrics) moves off 8787 when another cluster holds it
pytestmark = pytest.mark.filterwarnings("ignore:Port 8787 is already in use")

from trajgen.batch.dask_executor import CHILD_MARK  # noqa: E402  (after the skip: imports nothing of Dask)


@pytest.fixture(scope="module")
def scheduler():
    """A LocalCluster of 2 single-threaded worker processes on 127.0.0.1; its address. Its
    scheduler gives up on a task at the first loss of its worker (allowed-failures 0)."""
    import dask

    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                           dashboard_address=None)
    try:
        yield cluster.scheduler_address
    finally:
        cluster.close()


@pytest.fixture()
def data(tmp_path: Path) -> Path:
    d = tmp_path / "data"
    d.mkdir()
    return d


def _job_processes() -> list[int]:
    """The job processes of the cluster's workers: descendants of this process marked CHILD_MARK."""
    found, todo = [], [os.getpid()]
    while todo:
        pid = todo.pop()
        try:
            kids = [int(c) for t in Path(f"/proc/{pid}/task").iterdir()
                    for c in (t / "children").read_text().split()]
        except OSError:
            continue
        for c in kids:
            try:
                if CHILD_MARK.encode() in Path(f"/proc/{c}/cmdline").read_bytes():
                    found.append(c)
            except OSError:
                pass
            todo.append(c)
    return found


class _Batch:
    """``run_batch(..., executor="dask")`` in a thread (the test kills processes meanwhile)."""

    def __init__(self, manifest: Path, out: Path, scheduler: str) -> None:
        self.log: list[tuple[str, str, str]] = []
        self.code: int | None = None
        self.thread = threading.Thread(target=self._run, args=(manifest, out, scheduler), daemon=True)
        self.thread.start()

    def _run(self, manifest: Path, out: Path, scheduler: str) -> None:
        def event(what, rec, done, total):
            self.log.append((what, rec["id"], rec.get("status", "")))

        res = run_batch(read_manifest(manifest), out, report_html=False, executor="dask", scheduler=scheduler,
                        on_event=event)
        self.code = res.exit_code

    def wait(self, timeout: float = 60) -> int | None:
        self.thread.join(timeout)
        return self.code


def _parent(pid: int) -> int | None:
    try:
        return int(Path(f"/proc/{pid}/status").read_text().split("PPid:")[1].split()[0])
    except (OSError, IndexError, ValueError):
        return None


def test_dask_run_writes_what_a_local_run_writes(tmp_path, data, scheduler):
    _cells(data)
    _path(data, "a.csv", 8)
    _path(data, "b.csv", 9)
    man = _manifest(data, [
        "id,cell,path,size",
        "a,cells/ok/pa10_roughing.yaml,a.csv,",
        "b45,cells/ok/pa10_roughing.yaml,b.csv,45",
        "far,cells/far/pa10_roughing.yaml,a.csv,",
    ])
    ref = tmp_path / "ref"
    local = run_batch(read_manifest(man), ref, jobs=1, report_html=False)
    assert local.exit_code == 3 and [r["status"] for r in local.records] == ["ok", "ok", "not_converged"]

    out = tmp_path / "out"
    args = ["batch", str(man), "--out", str(out), "--executor", "dask", "--scheduler", scheduler,
            "--no-report"]
    res = CliRunner().invoke(cli, [*args, "--json"])
    assert res.exit_code == 3, res.output
    for jid in ("a", "b45", "far"):
        assert f"trajgen batch: {jid}: started" in res.stderr
        files = _job_files(out, jid)
        assert files == _job_files(ref, jid)  # program.csv & co., report.json, graded path.csv: same bytes
    assert b"," in _job_files(out, "a")["program.csv"] and "path.csv" in _job_files(out, "b45")
    (rows, summary), (rows_ref, _) = _summary(out), _summary(ref)
    assert [{k: r[k] for k in STABLE} for r in rows] == [{k: r[k] for k in STABLE} for r in rows_ref]
    assert json.loads(res.stdout) == summary and summary["counts"]["not_converged"] == 1
    assert not [p for p in out.iterdir() if p.name.startswith((".tmp-", ".old-"))]
    # the record of a job run on a worker holds the same skip key: a second run skips the ok jobs
    stamp = (out / "a" / "program.csv").stat().st_mtime_ns
    ok = _manifest(data, ["id,cell,path,size", "a,cells/ok/pa10_roughing.yaml,a.csv,",
                          "b45,cells/ok/pa10_roughing.yaml,b.csv,45"], "ok.csv")
    args[1] = str(ok)
    res2 = CliRunner().invoke(cli, args)
    assert res2.exit_code == 0, res2.output
    assert "2 skipped as unchanged" in res2.stderr and "started" not in res2.stderr
    assert (out / "a" / "program.csv").stat().st_mtime_ns == stamp


def test_a_job_process_killed_on_a_worker_is_a_crash_and_the_batch_goes_on(tmp_path, data, scheduler):
    _cells(data)
    _path(data, "short.csv", 8)
    long_path(data / "full.csv", ROUGHING)  # three laps: runs long enough to be killed
    man = _manifest(data, ["id,cell,path", "short,cells/ok/pa10_roughing.yaml,short.csv",
                           "full,cells/ok/pa10_roughing.yaml,full.csv"])
    out = tmp_path / "out"
    batch = _Batch(man, out, scheduler)
    deadline = time.time() + 60
    while not ((out / "short").is_dir() and (out / ".tmp-full").is_dir()) and time.time() < deadline:
        time.sleep(0.05)
    assert (out / ".tmp-full").is_dir(), batch.log
    victims = _job_processes()  # full's (busy) and short's (idle) job processes
    assert 1 <= len(victims) <= 2
    for pid in victims:
        os.kill(pid, signal.SIGSEGV)
    assert batch.wait() == 1, batch.log
    rows, _ = _summary(out)
    by = {r["id"]: r for r in rows}
    assert by["short"]["status"] == "ok"
    assert by["full"]["status"] == "error" and by["full"]["kind"] == "crash"
    assert "SIGSEGV" in by["full"]["message"] and "Dask worker tcp://127.0.0.1:" in by["full"]["message"]
    rep = json.loads((out / "full" / "report.json").read_text())
    assert rep["status"] == "error" and rep["error"]["kind"] == "crash"
    assert sorted(p.name for p in (out / "full").iterdir()) == ["batch.json", "report.json"]

    # the workers live on, a killed job process is replaced at the next job; an overrunning
    # job is stopped (its time counted from its start on the worker)
    man = _manifest(data, ["id,cell,path", "full,cells/ok/pa10_roughing.yaml,full.csv"], "one.csv")
    res = run_batch(read_manifest(man), tmp_path / "again", timeout_s=2.0, report_html=False,
                    executor="dask", scheduler=scheduler)
    rec = res.records[0]
    assert res.exit_code == 1 and rec["status"] == "error" and rec["kind"] == "timeout", rec
    assert 2.0 <= rec["wall_time_s"] < 10
    assert "2 s limit" in rec["message"]


def test_a_lost_dask_worker_is_a_crash_and_the_cluster_goes_on(tmp_path, data, scheduler):
    _cells(data)
    long_path(data / "full.csv", ROUGHING)
    man = _manifest(data, ["id,cell,path", "full,cells/ok/pa10_roughing.yaml,full.csv"])
    out = tmp_path / "out"
    batch = _Batch(man, out, scheduler)
    deadline = time.time() + 60
    while not (out / ".tmp-full").is_dir() and time.time() < deadline:
        time.sleep(0.05)
    assert (out / ".tmp-full").is_dir(), batch.log
    with distributed.Client(scheduler, set_as_default=False) as client:
        addr = next(a for a, keys in client.processing().items() if keys)  # the worker running the job
        pid = client.run(os.getpid, workers=[addr])[addr]
    orphans = [p for p in _job_processes() if _parent(p) == pid]
    assert len(orphans) == 1  # the job process of that worker
    os.kill(pid, signal.SIGKILL)
    assert batch.wait() == 1, batch.log
    rows, _ = _summary(out)
    assert rows[0]["status"] == "error" and rows[0]["kind"] == "crash"
    assert "the Dask worker running the job was lost (KilledWorker" in rows[0]["message"]
    assert ("done", "full", "error") in batch.log
    assert json.loads((out / "full" / "report.json").read_text())["error"]["kind"] == "crash"
    # the dead worker's job process killed itself (its socket closed): nothing goes on writing
    deadline = time.time() + 5
    while _alive(orphans[0]) and time.time() < deadline:
        time.sleep(0.05)
    assert not _alive(orphans[0])


def test_an_unreachable_scheduler_exits_2_naming_it(tmp_path, data):
    _cells(data)
    _path(data, "a.csv", 8)
    man = _manifest(data, ["id,cell,path", "a,cells/ok/pa10_roughing.yaml,a.csv"])
    out = tmp_path / "out"
    t0 = time.perf_counter()
    res = CliRunner().invoke(cli, ["batch", str(man), "--out", str(out), "--executor", "dask", "--scheduler",
                                   "tcp://127.0.0.1:1", "--connect-timeout", "1"])
    assert res.exit_code == 2, res.output
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:1" in res.stderr
    assert "Traceback" not in res.output and time.perf_counter() - t0 < 15
    assert not out.exists()  # nothing ran, not even the lock was taken
    with distributed.LocalCluster(n_workers=0, processes=True, host="127.0.0.1", dashboard_address=None) as empty:
        res = CliRunner().invoke(cli, ["batch", str(man), "--out", str(out), "--executor", "dask", "--scheduler",
                                       empty.scheduler_address, "--connect-timeout", "1"])
    assert res.exit_code == 2 and f"the Dask scheduler at {empty.scheduler_address} has no workers" in res.stderr
    assert not out.exists()
    for bad, needle in ((["--executor", "dask"], "needs --scheduler"),
                        (["--executor", "dask", "--scheduler", "127.0.0.1"], "expected tcp://host:port"),
                        (["--scheduler", "tcp://127.0.0.1:8786"], "applies to --executor dask"),
                        (["--executor", "dask", "--scheduler", "tcp://127.0.0.1:1", "-j", "2"], "-j/--jobs")):
        res = CliRunner().invoke(cli, ["batch", str(man), "--out", str(out), *bad])
        assert res.exit_code == 2 and needle in res.stderr, (bad, res.output)
