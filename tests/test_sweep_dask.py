"""``drillsim sweep --scheduler`` against real Dask schedulers and workers on 127.0.0.1
(issue 15): it never waits forever and never sends the client's paths.

- a refused port, an HTTP server (the dashboard), a server of another protocol, an empty
  address: one line, exit 2, within a few seconds (an unresolvable host is not tried here:
  resolving it would query the machine's name server, which is not on this machine);
- a scheduler without workers: an error after ``--worker-timeout``;
- workers in another working directory that cannot see the client's folder (a tmpfs mounted
  over it in their own mount namespace) still run every point: tasks carry file contents;
- all workers killed mid-sweep: the client ends within 30 s with the default timeout,
  exit 2, the finished rows saved (a second run resumes from them, as any sweep);
- the scheduler killed mid-sweep: the same, at once.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

pytest.importorskip("distributed")

BUNDLED = Path(__file__).resolve().parents[1] / "fmu_src" / "drillsim" / "examples"
DASK = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
WORKER = [sys.executable, "-m", "distributed.cli.dask_worker"]


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("DRILLSIM_PURE_PYTHON", None)
    env.pop("DRILLSIM_DEBUG", None)
    return env


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def cli(args: list[str], cwd: Path, timeout: float = 120) -> tuple[subprocess.CompletedProcess,
                                                                      float]:
    began = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "drillsim", *args], cwd=cwd, env=_env(),
                          capture_output=True, text=True, timeout=timeout)
    return proc, time.monotonic() - began


def one_line(proc: subprocess.CompletedProcess, *words: str) -> str:
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("drillsim: error: ") and "internal error" not in last, proc.stderr
    for w in words:
        assert w in last, (w, last)
    return last


def _wait_port(port: int, timeout: float = 30.0) -> None:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                return
        except OSError:
            time.sleep(0.2)
    raise AssertionError(f"nothing listens on {port}")


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)


def start_scheduler(cwd: Path, timeout: float = 30.0) -> tuple[subprocess.Popen, str]:
    """A scheduler on a port the OS picks, and its address (read from its scheduler file): no
    port picked here and bound later, which another process, e.g. a test on another
    pytest-xdist worker, could take in between."""
    info = cwd / "scheduler.json"
    proc = subprocess.Popen([*DASK, "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                             "--scheduler-file", str(info)], cwd=cwd, env=_env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        try:
            address = json.loads(info.read_text(encoding="utf-8"))["address"]
            _wait_port(int(address.rsplit(":", 1)[1]))
            return proc, address
        except (OSError, ValueError, KeyError):
            assert proc.poll() is None, "the scheduler ended"
            time.sleep(0.2)
    _stop(proc)
    raise AssertionError("the scheduler wrote no address")


def _exactly_workers(address: str, n: int, timeout: float = 30.0) -> None:
    """Wait until the scheduler has exactly ``n`` workers (killed ones of an earlier test
    gone), or fail saying how many it has."""
    from distributed import Client

    with Client(address, timeout="10s") as client:
        t_end = time.monotonic() + timeout
        while (have := len(client.nthreads())) != n and time.monotonic() < t_end:
            time.sleep(0.2)
    assert have == n, f"{have} workers on the scheduler, expected this test's {n}"


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    proc, address = start_scheduler(tmp_path_factory.mktemp("scheduler"))
    try:
        yield address
    finally:
        _stop(proc)


def _can_hide() -> bool:
    if shutil.which("unshare") is None or os.geteuid() != 0:
        return False
    probe = subprocess.run(["unshare", "--mount", "--propagation", "private", "sh", "-c",
                            "mount -t tmpfs none /mnt && true"], capture_output=True)
    return probe.returncode == 0


def start_workers(address: str, n: int, cwd: Path, hide: Path | None) -> list[subprocess.Popen]:
    """``n`` single-threaded workers (no nanny) in ``cwd``; with ``hide``, each in its own
    mount namespace where a tmpfs covers that folder (the client's files are not there)."""
    procs = []
    for _ in range(n):
        cmd = [*WORKER, address, "--nthreads", "1", "--no-nanny", "--no-dashboard",
               "--host", "127.0.0.1"]
        if hide is not None:
            cmd = ["unshare", "--mount", "--propagation", "private", "sh", "-c",
                   'mount -t tmpfs none "$0" && exec "$@"', str(hide), *cmd]
        procs.append(subprocess.Popen(cmd, cwd=cwd, env=_env(), stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL))
    return procs


def _workers_joined(address: str, n: int, timeout: float = 60.0) -> None:
    from distributed import Client

    with Client(address, timeout="10s") as client:
        client.wait_for_workers(n, timeout=timeout)


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


# --------------------------------------------------------------------------- no hang

class _Server:
    """A TCP server on 127.0.0.1 that answers every connection with ``reply(data)``."""

    def __init__(self, greeting: bytes | None, http: bool = False):
        self.sock = socket.socket()
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen()
        self.port = self.sock.getsockname()[1]
        self.greeting, self.http = greeting, http
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        self.sock.settimeout(60)
        for _ in range(20):  # bounded
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            with conn:
                conn.settimeout(5)
                try:
                    if self.greeting is not None:
                        conn.sendall(self.greeting)
                    if self.http:
                        conn.recv(1024)
                        conn.sendall(b"HTTP/1.1 404 Not Found\r\nContent-Length: 0\r\n\r\n")
                    else:
                        time.sleep(4)
                except OSError:
                    pass

    def close(self) -> None:
        self.sock.close()


SWEEP = ["sweep", "string1_step", "--md-ft", "3000", "--method", "speed", "--quiet"]


def test_bad_scheduler_addresses_fail_fast(tmp_path: Path) -> None:
    refused = _free_port()
    cases = [
        (f"tcp://127.0.0.1:{refused}", ["connection refused", str(refused)]),
        ("bogus://127.0.0.1:1", ["unknown protocol 'bogus'"]),
        ("127.0.0.1:port", ["port 'port' is not a number"]),
        ("", ["--scheduler", "empty"]),
    ]
    for address, words in cases:
        proc, took = cli([*SWEEP, "--scheduler", address], tmp_path)
        one_line(proc, *words)
        assert took < 15, (address, took)
    http = _Server(None, http=True)
    other = _Server(b"SSH-2.0-OpenSSH_9.2\r\n")
    silent = _Server(None)
    try:
        for server, words in ((http, ["answers HTTP", "this looks like the dashboard port"]),
                              (other, ["speaks another protocol", "SSH-2.0"]),
                              (silent, ["sent nothing", "not a Dask scheduler"])):
            proc, took = cli([*SWEEP, "--scheduler", f"127.0.0.1:{server.port}"], tmp_path)
            one_line(proc, *words)
            assert took < 15, (words, took)
    finally:
        for s in (http, other, silent):
            s.close()
    assert not (tmp_path / "string1_step_sweep.csv").exists()


def test_a_scheduler_without_workers_is_an_error(tmp_path: Path, scheduler: str) -> None:
    proc, took = cli([*SWEEP, "--scheduler", scheduler, "--worker-timeout", "2"], tmp_path)
    one_line(proc, "no worker", "waited 2 s")
    assert took < 20


# --------------------------------------------------------------------------- real sweeps

def _client_files(folder: Path) -> Path:
    """A case naming its own survey and string CSVs by relative paths (client only)."""
    (folder / "my_survey.csv").write_text("md_ft,inc_deg,azi_deg\n0,0,0\n2000,0,0\n"
                                          "6000,20,45\n", encoding="utf-8")
    (folder / "my_string.csv").write_bytes(
        (BUNDLED / "strings" / "string1_dp_motor.csv").read_bytes())
    case = (BUNDLED / "cases" / "string1_step.toml").read_text(encoding="utf-8")
    case = case.replace('"vertical"', '"my_survey.csv"').replace('"string1_dp_motor"',
                                                                 '"my_string.csv"')
    (folder / "case.toml").write_text(case, encoding="utf-8")
    return folder / "case.toml"


@pytest.mark.skipif(not _can_hide(), reason="needs root and unshare to hide the client's files")
def test_workers_that_cannot_see_the_client_files_run_every_point(
        tmp_path_factory: pytest.TempPathFactory, scheduler: str) -> None:
    client_dir = tmp_path_factory.mktemp("client")
    worker_dir = tmp_path_factory.mktemp("worker")
    case = _client_files(client_dir)
    # the hiding works: in such a namespace the client's case file is not there
    hidden = subprocess.run(["unshare", "--mount", "--propagation", "private", "sh", "-c",
                             f'mount -t tmpfs none "{client_dir}" && test ! -e "{case}"'])
    assert hidden.returncode == 0
    workers = start_workers(scheduler, 2, worker_dir, hide=client_dir)
    try:
        _workers_joined(scheduler, 2)
        proc, _ = cli(["sweep", "case.toml", "--md-ft", "2500:3500:500", "--method", "speed",
                       "--scheduler", scheduler, "-o", "s.csv", "--quiet"], client_dir,
                      timeout=300)
    finally:
        for w in workers:
            _stop(w)
    assert proc.returncode == 0, proc.stderr
    rows = _rows(client_dir / "s.csv")
    assert [float(r["md_ft"]) for r in rows] == [2500.0, 3500.0, 3000.0] or \
        sorted(float(r["md_ft"]) for r in rows) == [2500.0, 3000.0, 3500.0]
    for r in rows:
        assert r["error"] == "", r["error"]
        assert float(r["dead_time_s"]) > 0 and math.isfinite(float(r["time_constant_s"]))
    # the same points in this process give the same numbers
    proc, _ = cli(["sweep", "case.toml", "--md-ft", "2500:3500:500", "--method", "speed",
                   "--workers", "1", "-o", "local.csv", "--quiet"], client_dir, timeout=300)
    assert proc.returncode == 0, proc.stderr
    local = {r["md_ft"]: r for r in _rows(client_dir / "local.csv")}
    for r in rows:
        for col in ("dead_time_s", "time_constant_s", "analytical_time_constant_s"):
            assert float(r[col]) == float(local[r["md_ft"]][col])


def test_killing_every_worker_ends_the_sweep_with_rows_saved(
        tmp_path_factory: pytest.TempPathFactory, scheduler: str) -> None:
    client_dir = tmp_path_factory.mktemp("client_kill")
    worker_dir = tmp_path_factory.mktemp("worker_kill")
    out = client_dir / "s.csv"
    workers = start_workers(scheduler, 2, worker_dir, hide=None)
    try:
        _workers_joined(scheduler, 2)
        _exactly_workers(scheduler, 2)
        args = ["sweep", "string1_step", "--md-ft", "2000:5000:250", "--method", "speed",
                "--scheduler", scheduler, "-o", str(out), "--quiet"]
        proc = subprocess.Popen([sys.executable, "-m", "drillsim", *args], cwd=client_dir,
                                env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
        t_end = time.monotonic() + 240
        while True:  # until at least two points are saved
            try:
                if len(_rows(out)) >= 2:
                    break
            except (OSError, csv.Error):
                pass
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < t_end, "no point finished"
            time.sleep(0.1)
        for w in workers:
            w.send_signal(signal.SIGKILL)
        killed = time.monotonic()
        try:
            _, err = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
            pytest.fail(f"the sweep still ran 60 s after every worker was killed "
                        f"({len(_rows(out))} rows saved); its stderr: {err[-3000:]}")
        took = time.monotonic() - killed
    finally:
        for w in workers:
            _stop(w)
    assert took < 30, took
    assert proc.returncode == 2, err
    assert "Traceback" not in err
    assert all(line.startswith("drillsim: ") for line in err.strip().splitlines()), err
    last = err.strip().splitlines()[-1]
    assert "no Dask worker for 20 s" in last and "finished rows saved in" in last, last
    saved = _rows(out)
    assert 2 <= len(saved) < 13
    assert all(r["error"] == "" for r in saved)
    print(f"all workers killed: client ended {took:.1f} s later, {len(saved)} rows saved")


def test_losing_the_scheduler_ends_the_sweep_with_rows_saved(
        tmp_path_factory: pytest.TempPathFactory) -> None:
    client_dir = tmp_path_factory.mktemp("client_lost")
    out = client_dir / "s.csv"
    sched, address = start_scheduler(client_dir)
    workers: list[subprocess.Popen] = []
    try:
        workers = start_workers(address, 1, client_dir, hide=None)
        _workers_joined(address, 1)
        args = ["sweep", "string1_step", "--md-ft", "2000:5000:250", "--method", "speed",
                "--scheduler", address, "-o", str(out), "--quiet"]
        proc = subprocess.Popen([sys.executable, "-m", "drillsim", *args], cwd=client_dir,
                                env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
        t_end = time.monotonic() + 240
        while True:
            try:
                if len(_rows(out)) >= 1:
                    break
            except (OSError, csv.Error):
                pass
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < t_end, "no point finished"
            time.sleep(0.1)
        sched.send_signal(signal.SIGKILL)
        lost = time.monotonic()
        _, err = proc.communicate(timeout=60)
        took = time.monotonic() - lost
    finally:
        _stop(sched)
        for w in workers:
            _stop(w)
    assert took < 30, took
    assert proc.returncode == 2, err
    lines = err.strip().splitlines()
    assert all(line.startswith("drillsim: ") for line in lines), err  # no logged tracebacks
    assert "lost the scheduler" in lines[-1] and "finished rows saved in" in lines[-1]
    assert 1 <= len(_rows(out)) < 13


def test_a_dask_executor_handed_in_is_watched_too(tmp_path: Path, scheduler: str) -> None:
    """The studies pass ``Client.get_executor()``: the sweep uses its client (and its
    lost-worker watch) and leaves the client open for the caller."""
    from distributed import Client

    from drillsim.analysis import sweep as sw

    workers = start_workers(scheduler, 1, tmp_path, hide=None)
    try:
        _workers_joined(scheduler, 1)
        spec = sw.make_spec("string1_step", "3000:3500:500", method="speed")
        with Client(scheduler, timeout="10s") as client:
            rows = sw.run_sweep(spec, executor=client.get_executor(pure=False),
                                output=tmp_path / "s.csv")
            assert client.status == "running"
    finally:
        for w in workers:
            _stop(w)
    assert [r["md_ft"] for r in rows] == [3000.0, 3500.0]
    assert all(r["error"] == "" and r["dead_time_s"] > 0 for r in rows)
