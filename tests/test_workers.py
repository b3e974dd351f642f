"""Worker processes die with the process that started them, also after a kill -9 of it."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import smokeclean
from smokeclean.filters.neighbors import query_workers
from smokeclean.workers import worker_pool

from conftest import box_tunnel_scan

pytestmark = pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")


def children(pid: int) -> set[int]:
    """The pids whose parent is ``pid``."""
    found = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.add(int(stat.parent.name))
    return found


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def wait_until(condition, seconds: float = 30.0) -> bool:
    deadline = time.time() + seconds
    while time.time() < deadline:
        if condition():
            return True
        time.sleep(0.05)
    return condition()


def _threads_in_worker(_: int) -> int:
    return query_workers()


def test_workers_query_on_one_thread_and_the_parent_is_left_as_it_was():
    before = os.environ.get("SMOKECLEAN_QUERY_THREADS")
    with worker_pool(2) as pool:
        assert list(pool.map(_threads_in_worker, range(4))) == [1, 1, 1, 1]
    assert os.environ.get("SMOKECLEAN_QUERY_THREADS") == before
    assert query_workers() == int(before or -1)


@pytest.mark.parametrize("start_method", ["fork", "spawn"])
def test_workers_die_when_their_parent_is_killed(tmp_path, start_method):
    script = textwrap.dedent(f"""
        import time
        from smokeclean.workers import worker_pool
        with worker_pool(2, {start_method!r}) as pool:
            futures = [pool.submit(time.sleep, 120) for _ in range(2)]
            print("running", flush=True)
            time.sleep(120)
    """)
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        assert parent.stdout.readline().strip() == "running"
        assert wait_until(lambda: len(children(parent.pid)) >= 2)
        workers = children(parent.pid)
        assert parent.poll() is None and all(alive(w) for w in workers)  # mid-run
        parent.send_signal(signal.SIGKILL)
        parent.wait()
        assert wait_until(lambda: not any(alive(w) for w in workers), 10)
    finally:
        parent.kill()


def test_leaving_the_pool_by_an_error_stops_a_worker_mid_task():
    others = children(os.getpid())  # e.g. the rendering child of an earlier test
    with pytest.raises(RuntimeError):
        with worker_pool(1) as pool:
            pool.submit(time.sleep, 120)
            assert wait_until(lambda: len(children(os.getpid()) - others) >= 1)
            workers = children(os.getpid()) - others
            raise RuntimeError("stop")
    assert wait_until(lambda: not any(alive(w) for w in workers), 10)


@pytest.mark.parametrize("command,written_reports", [("batch", "run1/reports/*.report.json"),
                                                     ("filter", "*.report.json")])
def test_kill_9_leaves_no_worker_running_or_writing(tmp_path, command, written_reports):
    scans = tmp_path / "run1" / "scans"
    scans.mkdir(parents=True)
    count = 60
    for i in range(count):
        smokeclean.save(box_tunnel_scan(seed=i, beams=32, columns=1024), scans / f"{i:06d}.pcd")
    out = tmp_path / "out"
    process = subprocess.Popen([sys.executable, "-m", "smokeclean", command, str(scans.parent),
                                "-o", str(out), "-j", "2"], stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
    try:
        reports = lambda: list(out.glob(written_reports))  # noqa: E731
        assert wait_until(lambda: len(reports()) >= 2, 120)
        workers = children(process.pid)
        assert process.poll() is None and len(reports()) < count  # killed mid-run
        assert len(workers) >= 2 and all(alive(w) for w in workers)
        process.send_signal(signal.SIGKILL)
        process.wait()
        assert wait_until(lambda: not any(alive(w) for w in workers), 10)
        written = len(reports())
        time.sleep(1.0)
        assert len(reports()) == written
    finally:
        process.kill()
