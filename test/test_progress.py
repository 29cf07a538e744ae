"""Progress bars: on a terminal only, silent with --quiet, in CI and in pipes (issue 13, item 3)."""
from __future__ import annotations

import fcntl
import io
import os
import pty
import struct
import subprocess
import sys
import termios
from pathlib import Path

import pytest

from clutch_twin import progress as P

ROOT = Path(__file__).resolve().parents[1]
CSV = ROOT / "config" / "csv_maps" / "example_bench.csv"
CSV_MAP = ROOT / "config" / "csv_maps" / "example_map.yaml"


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.mark.parametrize("tty, quiet, ci, shown", [
    (True, False, None, True),
    (True, True, None, False),
    (True, False, "true", False),
    (False, False, None, False),
])
def test_bar_only_on_a_terminal_without_quiet_or_ci(monkeypatch: pytest.MonkeyPatch, tty: bool,
                                                    quiet: bool, ci: str | None,
                                                    shown: bool) -> None:
    monkeypatch.setattr(sys, "stderr", _Tty() if tty else io.StringIO())
    if ci is None:
        monkeypatch.delenv("CI", raising=False)
    else:
        monkeypatch.setenv("CI", ci)
    bar = P.progress(total=10, desc="work", quiet=quiet)
    bar.update(10)
    bar.close()
    assert (not isinstance(bar, P._Silent)) == shown
    assert ("work" in sys.stderr.getvalue()) == shown


def _on_a_terminal(argv: list[str]) -> tuple[int, str]:
    """Run the CLI with stderr on a pseudo-terminal; returns (exit code, what the terminal got)."""
    master, slave = pty.openpty()
    # a real terminal has a size; a fresh pty is 0 x 0, where tqdm draws nothing
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    proc = subprocess.Popen([sys.executable, "-m", "clutch_twin.cli", *argv], stdout=subprocess.PIPE,
                            stderr=slave, env=env, cwd=ROOT)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 4096)
        except OSError:
            break
        if not data:
            break
        chunks.append(data)
    code = proc.wait(timeout=120)
    proc.stdout.close()  # type: ignore[union-attr]
    os.close(master)
    return code, b"".join(chunks).decode("utf-8", "replace")


def test_export_draws_a_bar_on_a_terminal_and_none_with_quiet(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    code, _ = _on_a_terminal(["import-csv", str(CSV), "--map", str(CSV_MAP), "--out", str(bag),
                              "--quiet"])
    assert code == 0
    code, shown = _on_a_terminal(["export", str(bag), "--format", "csv", "--out",
                                  str(tmp_path / "a.csv")])
    assert code == 0 and "export csv" in shown and "row" in shown
    code, shown = _on_a_terminal(["export", str(bag), "--format", "csv", "--out",
                                  str(tmp_path / "b.csv"), "--quiet"])
    assert code == 0 and "export csv" not in shown


def test_delayed_bar_stays_silent_for_short_work(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, "stderr", _Tty())
    monkeypatch.delenv("CI", raising=False)
    bar = P.progress(total=3, desc="short", delay=30.0)
    bar.update(3)
    bar.close()
    assert "short" not in sys.stderr.getvalue()
