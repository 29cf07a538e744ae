"""The judder study's logging pattern (cycle 1, then every 4th) as ``log_every`` of a repeat block:
validated, in the key table and the JSON schema, honoured by the dyno's bag and reported by
`analyze judder` under the program's cycle numbers."""
from __future__ import annotations

import io
import json
import math
from contextlib import redirect_stdout
from pathlib import Path

import numpy as np
import pytest

from clutch_twin.bag.reader import read_topics
from clutch_twin.cli import main
from clutch_twin.programs.schema import SECTIONS, ProgramError, load_program

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "config" / "centrifugal_dyno.yaml"

PROGRAM = """\
name: judder_logged
description: 9 short cycles, logged as the study did (1, 4, 8)
steps:
  - name: idle
    set: {{motor_speed: 172.788, load_motor_torque: 2.2}}
    wait: {{time: 0.5}}
  - repeat: {count}
    name: cycle
    log_every: {every}
    steps:
      - name: ramp
        set: {{motor_speed: {{ramp_to: 420.97, duration: 1.0}}, load_motor_torque: 2.2}}
        wait: {{time: 1.0}}
      - name: hold
        wait: {{time: 1.0}}
      - name: release
        set: {{motor_speed: {{ramp_to: 172.788, duration: 0.5}}}}
        wait: {{time: 0.5}}
      - name: cool-down
        set: {{load_motor_torque: 6.0}}
        wait: {{time: 1.5}}
"""


def write(tmp_path: Path, count: object = 9, every: object = 4) -> Path:
    path = tmp_path / "program.yaml"
    path.write_text(PROGRAM.format(count=count, every=every))
    return path


@pytest.mark.parametrize("count, every, logged", [
    (9, 4, [1, 4, 8]),
    (100, 4, [1] + list(range(4, 101, 4))),
    (3, 1, [1, 2, 3]),
    (5, 10, [1]),
])
def test_log_every_marks_cycle_one_and_every_nth(tmp_path, count, every, logged) -> None:
    program = load_program(write(tmp_path, count, every), [])
    cycles = [s for s in program.steps if "[cycle" in s.name]
    assert len(cycles) == 4 * count
    got = sorted({int(s.name.split("[cycle ")[1].split("/")[0]) for s in cycles if s.log})
    assert got == logged
    assert program.steps[0].log            # a step outside the block is always logged
    if count == 100 and every == 4:
        assert len(got) == 26              # the study's 26 sets of 100 cycles


@pytest.mark.parametrize("every, reason", [
    (0, "whole number >= 1"), (2.5, "whole number >= 1"), ("true", "whole number >= 1"),
    ("four", "whole number >= 1")])
def test_a_bad_log_every_is_refused_naming_the_key(tmp_path, every, reason) -> None:
    with pytest.raises(ProgramError, match=rf"steps\[1\]\.log_every.*{reason}"):
        load_program(write(tmp_path, 9, every), [])


def test_log_every_is_in_the_key_table_and_the_shipped_json_schema() -> None:
    from clutch_twin.programs.json_schema import program_schema
    assert SECTIONS["repeat"]["log_every"].kind == "count"
    shipped = json.loads((REPO / "config" / "programs" / "program.schema.json").read_text())
    assert shipped == json.loads(json.dumps(program_schema()))
    assert "log_every" in json.dumps(shipped)


@pytest.fixture(scope="module")
def logged_bag(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("logged")
    out = tmp / "bag"
    assert main(["run", "--config", str(CONFIG), "--program", str(write(tmp)),
                 "--out", str(out)]) == 0
    return out


def cycle_windows(bag: Path) -> dict[int, tuple[float, float]]:
    """Program cycle -> (start, end) [s] from the status steps (idle = cycle 0)."""
    st = read_topics(bag, ["/bench/controller/status"])["/bench/controller/status"]
    spans: dict[int, list[float]] = {}
    for t, m in zip(st.t, st.fields["messages"]):
        name = m["values"].get("step_name", "")
        c = int(name.split("[cycle ")[1].split("/")[0]) if "[cycle " in name else 0
        spans.setdefault(c, [math.inf, -math.inf])
        spans[c][0] = min(spans[c][0], t)
        spans[c][1] = max(spans[c][1], t)
    return {c: (a, b) for c, (a, b) in spans.items()}


def test_the_bag_holds_exactly_the_logged_cycles(logged_bag: Path) -> None:
    data = read_topics(logged_bag, ["/bench/truth/joint_states",
                                    "/bench/sensors/acceleration/vertical",
                                    "/bench/controller/status"])
    truth = data["/bench/truth/joint_states"].t
    # 0.5 s idle + cycles 1, 4, 8 of 4 s each, one truth sample per 1 ms period
    assert len(truth) == 500 + 3 * 4000
    cycle_of = np.full(len(truth), -1)
    # cycle c runs from 0.5 + 4 (c - 1) s to 0.5 + 4 c s (period stamps (start, end])
    for c in range(0, 10):
        lo, hi = (0.0, 0.5) if c == 0 else (0.5 + 4.0 * (c - 1), 0.5 + 4.0 * c)
        cycle_of[(truth > lo + 1e-6) & (truth <= hi + 1e-6)] = c
    assert sorted(set(cycle_of.tolist())) == [0, 1, 4, 8]
    assert np.bincount(cycle_of)[[1, 4, 8]].tolist() == [4000, 4000, 4000]
    acc = data["/bench/sensors/acceleration/vertical"].t
    # 5120 Hz over the 12.5 s logged; the 1/5120 s sample grid is not on the window edges:
    # up to one sample more or less at each of the window's 6 edges
    assert len(acc) == pytest.approx(5120 * 12.5, abs=6)
    assert not ((acc > 4.5 + 0.01) & (acc < 12.5 - 0.01)).any()     # cycles 2 and 3: nothing
    # the program record stays whole: the status covers every cycle
    assert set(cycle_windows(logged_bag)) == set(range(10))


def test_analyze_judder_reports_the_logged_cycles_under_their_numbers(logged_bag: Path) -> None:
    buf = io.StringIO()
    with redirect_stdout(buf):
        assert main(["analyze", "judder", str(logged_bag), "--json"]) == 0
    report = json.loads(buf.getvalue())
    assert [c["cycle"] for c in report["cycles"]] == [1, 4, 8]
    assert all(math.isfinite(c["ts"]) and math.isfinite(c["td"]) for c in report["cycles"])


def test_the_shipped_study_program_logs_cycle_1_and_every_4th_of_100() -> None:
    program = load_program(REPO / "config" / "programs" / "judder_100_study.yaml", [])
    every = load_program(REPO / "config" / "programs" / "judder_100.yaml", [])
    logged = sorted({int(s.name.split("[cycle ")[1].split("/")[0]) for s in program.steps
                     if s.log and "[cycle " in s.name})
    assert logged == [1, *range(4, 101, 4)] and len(logged) == 26
    assert all(s.log for s in every.steps)
    # the same cycles otherwise
    assert [(s.name, s.set, s.wait) for s in program.steps] == \
        [(s.name, s.set, s.wait) for s in every.steps]
