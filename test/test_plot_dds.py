"""`plot` and `export`/`import-mdf` on a bag recorded over DDS (issue 13, items 1-2)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from clutch_twin.bag.reader import read_topics
from clutch_twin.cli import main
from clutch_twin.launcher import launch
from clutch_twin.plot.panels import build_figure

ROOT = Path(__file__).resolve().parents[1]
HMCVT = ROOT / "config" / "hmcvt.yaml"

PROGRAM = """\
name: dds_short
steps:
  - name: spin up
    set: {motor_speed: 230.38, brake_current: 0.14, valve: {k1: 0.0, k2: 0.0}}
    wait: {time: 0.5}
  - name: engage k1
    set: {valve: {k1: 1.0}}
    wait: {until: {slip_below: {pack: k1, value: 0.5}}, timeout: 4.0, on_timeout: continue}
  - name: hold
    wait: {time: 0.5}
"""


def _logs(folder: Path) -> str:
    return "\n".join(f"== {p.name}\n{p.read_text()[-2000:]}" for p in sorted(folder.glob("*.log")))


def test_dds_bag_plots_with_steps_and_phases_and_round_trips_through_mdf4(
        tmp_path: Path, ros_env: dict[str, str]) -> None:
    program = tmp_path / "program.yaml"
    program.write_text(PROGRAM)
    dds = tmp_path / "dds"
    code = launch(HMCVT, program, record=dds, extra_env=ros_env, startup_timeout=90,
                  composed=True, log_dir=tmp_path / "logs")
    assert code == 0, _logs(tmp_path / "logs")
    fig = build_figure(dds)
    keys = [p.key for p in fig.panels]
    assert keys[:6] == ["speed", "slip", "torque", "pressure", "temperature", "power"]
    assert "dds_short" in fig.title
    assert [b.label for b in fig.steps] == ["0: spin up", "1: engage k1", "2: hold"]
    assert [b.label for b in fig.phases["k1"]] == ["fill", "torque phase", "inertia phase",
                                                    "locked"]
    # wall-clock stamps: drawn from the bag's start
    assert fig.panels[0].traces[0].t[0] < 1.0
    assert main(["plot", str(dds), "--out", str(tmp_path / "dds.png")]) == 0
    mf4, mp, back = tmp_path / "dds.mf4", tmp_path / "map.yaml", tmp_path / "back"
    assert main(["export", str(dds), "--format", "mdf4", "--out", str(mf4),
                 "--write-map", str(mp)]) == 0
    assert main(["import-mdf", str(mf4), "--map", str(mp), "--out", str(back)]) == 0
    a = read_topics(dds, ["sensors/pressure/k1"])["sensors/pressure/k1"]
    b = read_topics(back, ["sensors/pressure/k1"])["sensors/pressure/k1"]
    # stamps of wall time (~1.7e9 s) survive MDF4's float64 seconds to well below 1 µs
    assert np.max(np.abs(np.sort(a.t) - b.t)) < 1e-6
    np.testing.assert_array_equal(a.fields["fluid_pressure"][np.argsort(a.t, kind="stable")],
                                  b.fields["fluid_pressure"])
