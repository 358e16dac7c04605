"""arm-tune drivers that die and resume, alone or sharing a study: on SQLite, a journal
file, and a real PostgreSQL server (Debian's ``postgresql``, started here on a Unix
socket in a temporary directory; skipped, with the reason, where its binaries are absent).

A driver is SIGKILLed mid-trial while another works on the same study; the survivor must
fail the dead driver's running trial (its heartbeat stopped), never evaluate a parameter
set twice, and count only complete trials; a third driver then resumes the study the same
way. The server's password reaches no output and no file.
"""

from __future__ import annotations

import json
import os
import pwd
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import optuna
import pytest
from optuna.storages import BaseStorage

from arm_controller.tuning.shared import holds_parameters

ROOT = Path(__file__).resolve().parents[2]
PASSWORD = "s3cret-Pg-word"  # the server's password for user arm; must appear in no output or file
COMMON = ["--controller", "nftsmc_tde", "--workers", "1", "--duration", "1", "--heartbeat", "0.5",
          "--study-name", "shared", "--max-torque-rms", "1e3", "--max-chattering", "1e7"]


def _postgres_bin() -> Path | None:
    """The directory of Debian's PostgreSQL server binaries (the newest major), or one on PATH."""
    found = sorted(Path("/usr/lib/postgresql").glob("*/bin/initdb"), key=lambda p: int(p.parts[4]))
    if found:
        return found[-1].parent
    on_path = shutil.which("initdb")
    return Path(on_path).parent if on_path else None


class Postgres:
    """A PostgreSQL server of its own: a data directory and a Unix socket in a temporary
    directory, no TCP; password (scram) authentication for user ``arm``. initdb and
    postgres refuse to run as root: as root they run as the ``postgres`` user (runuser)."""

    def __init__(self, bindir: Path) -> None:
        self.bindir = bindir
        self.root = Path(tempfile.mkdtemp(prefix="arm-pg-"))
        self.data, self.socket = self.root / "data", self.root / "socket"
        self.socket.mkdir()
        (self.root / "pw").write_text(PASSWORD + "\n")
        self.as_user: list[str] = []
        if os.geteuid() == 0:
            try:
                user = pwd.getpwnam("postgres")
            except KeyError:
                shutil.rmtree(self.root)
                pytest.skip("PostgreSQL test: running as root and no 'postgres' user to run the server as")
            for path in (self.root, self.socket, self.root / "pw"):
                os.chown(path, user.pw_uid, user.pw_gid)
            self.as_user = ["runuser", "-u", "postgres", "--"]
        self._run("initdb", "-D", str(self.data), "-U", "arm", f"--pwfile={self.root / 'pw'}",
                  "--auth=scram-sha-256", "-E", "UTF8", "--no-instructions")
        self._run("pg_ctl", "-D", str(self.data), "-l", str(self.root / "log"), "-w", "-t", "60",
                  "-o", f"-k {self.socket} -c listen_addresses='' -c max_connections=40", "start")
        import psycopg

        with psycopg.connect(host=str(self.socket), user="arm", password=PASSWORD, dbname="postgres",
                             autocommit=True) as conn:
            conn.execute("CREATE DATABASE optuna")
        self.url = f"postgresql://arm:{PASSWORD}@/optuna?host={self.socket}"

    def _run(self, tool: str, *args: str) -> None:
        out = subprocess.run([*self.as_user, str(self.bindir / tool), *args], capture_output=True, text=True,
                             timeout=120, check=False)
        assert out.returncode == 0, f"{tool}: {out.stdout}{out.stderr}"

    def stop(self) -> None:
        if (self.data / "postmaster.pid").exists():
            subprocess.run([*self.as_user, str(self.bindir / "pg_ctl"), "-D", str(self.data), "-m", "immediate",
                            "-w", "stop"], capture_output=True, timeout=60, check=False)
        shutil.rmtree(self.root, ignore_errors=True)


@pytest.fixture(scope="module")
def postgres() -> Iterator[Postgres]:
    """A PostgreSQL server for this module (stopped after it); skipped where none is installed."""
    bindir = _postgres_bin()
    if bindir is None:
        pytest.skip("PostgreSQL test: no server binaries (initdb, pg_ctl); install Debian's postgresql "
                    "(.ci/run does)")
    server = Postgres(bindir)
    try:
        yield server
    finally:
        server.stop()


def _url(kind: str, tmp_path: Path, request: pytest.FixtureRequest) -> str:
    if kind == "sqlite":
        return f"sqlite:///{tmp_path / 'study.db'}"
    if kind == "journal":
        return f"journal:{tmp_path / 'study.log'}"
    server: Postgres = request.getfixturevalue("postgres")
    name = f"db{os.getpid()}_{int(time.monotonic() * 1000)}"
    import psycopg

    with psycopg.connect(host=str(server.socket), user="arm", password=PASSWORD, dbname="postgres",
                         autocommit=True) as conn:
        conn.execute(f"CREATE DATABASE {name}")
    return server.url.replace("/optuna?", f"/{name}?")


def _driver(url: str, out: Path, trials: int) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "arm_controller.cli.tune", *COMMON, "--trials", str(trials),
                             "--storage", url, "--out", str(out)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _finish(proc: subprocess.Popen[str], timeout: float = 300) -> tuple[str, str]:
    try:
        return proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _wait_running(storage: BaseStorage, pid: int, timeout: float = 240) -> None:
    """Until the driver of ``pid`` has told a trial and runs the next (read from the storage
    itself each time: optuna's cache of a study may miss a trial another process made)."""
    deadline = time.monotonic() + timeout
    study_id = None
    while time.monotonic() < deadline:
        time.sleep(0.05)
        if study_id is None:
            try:
                study_id = storage.get_study_id_from_name("shared")
            except KeyError:
                continue
        mine = [t.state for t in storage.get_all_trials(study_id, deepcopy=False)
                if str(t.user_attrs.get("worker", "")).endswith(f":{pid}")]
        if optuna.trial.TrialState.COMPLETE in mine and optuna.trial.TrialState.RUNNING in mine:
            return
    raise AssertionError(f"driver {pid} never ran a second trial")


def _check(url: str, complete_at_least: int, running_allowed: bool = False) -> list[optuna.trial.FrozenTrial]:
    """The study's trials, checked: none running (one, when ``running_allowed``), no parameter set
    held twice, enough complete."""
    from arm_controller.tuning.run import open_storage

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    trials = optuna.load_study(study_name="shared", storage=open_storage(url)).trials
    states = [t.state for t in trials]
    assert states.count(optuna.trial.TrialState.RUNNING) <= running_allowed, [(t.number, t.state) for t in trials]
    held = [tuple(sorted(t.params.items())) for t in trials if holds_parameters(t)]
    assert len(held) == len(set(held)), "a parameter set evaluated twice"
    assert states.count(optuna.trial.TrialState.COMPLETE) >= complete_at_least
    return trials


@pytest.mark.parametrize("kind", ["sqlite", "journal", "postgresql"])
def test_a_killed_driver_is_failed_and_the_study_resumes(tmp_path: Path, kind: str,
                                                         request: pytest.FixtureRequest) -> None:
    url = _url(kind, tmp_path, request)
    from arm_controller.tuning.run import open_storage

    storage = open_storage(url)  # here first: opening one takes seconds on a loaded machine
    doomed, survivor = _driver(url, tmp_path / "a", 16), _driver(url, tmp_path / "b", 16)
    try:
        _wait_running(storage, doomed.pid)
        doomed.send_signal(signal.SIGKILL)
        killed = time.monotonic()
        doomed.wait(timeout=30)
        outputs = [*_finish(survivor)]
        survived = time.monotonic() - killed
    finally:
        for proc in (doomed, survivor):
            _finish(proc, timeout=5)
    assert survivor.returncode == 0, outputs[1]
    # The survivor finished: no parameter set twice, 16 complete; the dead driver's running trial
    # is failed once it has missed 6 beats of 0.5 s, by the survivor if it was still at work then.
    grace = 6 * 0.5
    trials = _check(url, 16, running_allowed=survived < grace + 1.0)
    mine = [t for t in trials if str(t.user_attrs.get("worker", "")).endswith(f":{doomed.pid}")]
    assert any(t.state == optuna.trial.TrialState.COMPLETE for t in mine)
    # The study resumes to a larger total: the stale trial is failed, only complete trials count,
    # nothing repeats.
    time.sleep(max(0.0, grace + 0.5 - (time.monotonic() - killed)))
    again = _driver(url, tmp_path / "c", 18)
    outputs += _finish(again)
    assert again.returncode == 0, outputs[-1]
    trials = _check(url, 18)
    # Failed, and not by its runs (no error): a SIGKILL can land after the runs were recorded
    # and before the value was told (two storage calls), so the runs may be there.
    stale = [t for t in trials if str(t.user_attrs.get("worker", "")).endswith(f":{doomed.pid}")
             and t.state == optuna.trial.TrialState.FAIL and "error" not in t.user_attrs]
    assert len(stale) == 1, [(t.number, t.state) for t in trials]  # the trial it was running
    assert re.search(rf"arm-tune: trial {stale[0].number} of driver \S+:{doomed.pid} failed: its driver stopped",
                     outputs[1] + outputs[-1]), outputs
    # No password in any output or file (before: on stderr, and in best.json's storage and command).
    texts = [*outputs, *(p.read_text(errors="replace") for p in tmp_path.rglob("*") if p.is_file()
                         and "study" not in p.name)]
    assert not any(PASSWORD in text for text in texts)
    if kind == "postgresql":
        data = json.loads((tmp_path / "c" / "best.json").read_text())
        assert data["storage"].startswith("postgresql://arm:***@/") and "arm:***@" in data["command"]


def test_a_resumed_study_draws_new_parameters(tmp_path: Path) -> None:
    """Before: a resumed study's first trials repeated the first invocation's, set for set."""
    url = f"sqlite:///{tmp_path / 'study.db'}"
    for trials in (3, 6):
        proc = _driver(url, tmp_path / "out", trials)
        _, err = _finish(proc)
        assert proc.returncode == 0, err
    trials = _check(url, 6)
    assert len(trials) == 6 and all(t.state == optuna.trial.TrialState.COMPLETE for t in trials)
    data = json.loads((tmp_path / "out" / "best.json").read_text())
    assert data["trials"]["complete"] == 6
