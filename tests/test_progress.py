"""``trajgen run`` progress: a bar on stderr when stderr is a terminal (a real pty here), nothing
otherwise; the bar code is shared with ``trajgen batch``."""

from __future__ import annotations

import os
import pty
import select
import subprocess
import sys
from pathlib import Path

from trajgen.cli.progress import TerminalBar, WaypointProgress, format_eta

from .conftest import head_of_path

ROOT = Path(__file__).resolve().parent.parent


def _cmd(cell: Path, path: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "trajgen", "run", str(cell), str(path), "--out", str(out), "--no-report"]


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env["COLUMNS"] = "120"
    return env


def test_run_on_a_tty_shows_a_progress_bar(tmp_path, roughing_cell, roughing_path):
    path = head_of_path(tmp_path, roughing_path, 60)
    master, slave = pty.openpty()
    proc = subprocess.Popen(_cmd(roughing_cell, path, tmp_path / "out"), stdout=subprocess.PIPE,
                            stderr=slave, env=_env(), cwd=ROOT)
    os.close(slave)
    chunks = []
    while True:
        r, _, _ = select.select([master], [], [], 0.2)
        if r:
            try:
                data = os.read(master, 65536)
            except OSError:  # the child closed the pty
                break
            if not data:
                break
            chunks.append(data)
        elif proc.poll() is not None:
            break
    out, _ = proc.communicate(timeout=60)
    os.close(master)
    err = b"".join(chunks).decode("utf-8", "replace")
    assert proc.returncode == 0, err + out.decode()
    assert "\r\x1b[K[" in err  # the bar, redrawn in place
    assert "/60" in err and "s = " in err and "mm" in err
    assert "ETA" in err or "retiming" in err
    assert "60/60" in err  # the last waypoint reached
    assert err.endswith("\r\x1b[K")  # erased before the summary
    assert b"status ok" in out  # the summary line on stdout, after the bar was erased


def test_run_without_a_tty_prints_no_bar(tmp_path, roughing_cell, roughing_path):
    path = head_of_path(tmp_path, roughing_path, 20)
    proc = subprocess.run(_cmd(roughing_cell, path, tmp_path / "out"), capture_output=True, env=_env(), cwd=ROOT,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr.decode()
    assert proc.stderr == b""  # cron and Make logs stay clean
    assert b"\r" not in proc.stdout and b"ETA" not in proc.stdout and b"status ok" in proc.stdout


class _Stream:
    """Records every write (a StringIO would let the carriage returns overwrite its text)."""

    def __init__(self) -> None:
        self.parts: list[str] = []

    def write(self, text: str) -> None:
        self.parts.append(text)

    def flush(self) -> None:
        pass

    def isatty(self) -> bool:
        return False

    def getvalue(self) -> str:
        return "".join(self.parts)


def test_waypoint_progress_text_and_eta(monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")
    buf = _Stream()
    t = iter([0.0, 1.0, 2.0, 3.0, 4.0, 10.0, 11.0])
    prog = WaypointProgress(TerminalBar(buf, tty=True), clock=lambda: next(t))
    for i in range(4):  # 1 s per waypoint → ETA (10 − done) s
        prog(i, 10, 2.5 * i)
    text = buf.getvalue()
    assert "4/10" in text and "s = 8 mm" in text and "ETA 6 s" in text
    prog(0, 10, 0.0)  # a new start (seed): the index goes back
    assert "start 2" in buf.getvalue()
    prog(9, 10, 40.0)
    assert "10/10" in buf.getvalue() and "retiming" in buf.getvalue()
    assert format_eta(185) == "3 min 05 s"
    quiet = _Stream()
    WaypointProgress(TerminalBar(quiet, tty=False))(0, 10, 0.0)
    assert quiet.getvalue() == ""
