"""The DDS recorder's ``log_every`` (clutch_twin.nodes.log_gate, no ROS): which received
samples it keeps, decided from ``controller/status`` as the in-process dyno decides."""
from __future__ import annotations

from pathlib import Path

import pytest

from clutch_twin.bag.imu import IMU_TYPE, encode_imu_block
from clutch_twin.bag.messages import encode_float64, encode_joint_state, encode_status
from clutch_twin.bag.topics import FLOAT64_TYPE, JOINT_STATE_TYPE, STATUS_TYPE
from clutch_twin.nodes.log_gate import LogGate, header_stamp
from clutch_twin.nodes.status import device_status, program_status
from clutch_twin.programs.schema import load_program

MS = 1_000_000
TRUTH = "/bench/truth/joint_states"
STATUS = "/bench/controller/status"
ACC = "/bench/sensors/acceleration/vertical"
CMD = "/bench/motor/speed_command"

PROGRAM = """\
name: gated
steps:
  - name: idle
    wait: {time: 0.01}
  - repeat: 3
    name: cycle
    log_every: 3
    steps:
      - name: run
        set: {motor_speed: 100.0}
        wait: {time: 0.01}
"""


@pytest.fixture
def gate(tmp_path: Path) -> LogGate:
    path = tmp_path / "p.yaml"
    path.write_text(PROGRAM)
    program = load_program(path, [])
    assert [s.log for s in program.steps] == [True, True, False, True]
    return LogGate(program)


def truth(ms: int, recv_delay: int = 100_000) -> tuple:
    stamp = ms * MS
    return (TRUTH, JOINT_STATE_TYPE, encode_joint_state(stamp, ["a"], [0.0], [1.0], [0.0]),
            stamp + recv_delay, 0)


def status(step: int, received: int, state: str = "running", name: str = "gated") -> tuple:
    return (STATUS, STATUS_TYPE, program_status(name, state, step, f"s{step}", ""), received, 0)


def imu(ms: float, received: int) -> tuple:
    stamp = int(ms * MS)
    row = encode_imu_block([stamp], [1.0], "vertical")[0].tobytes()
    return (ACC, IMU_TYPE, row, received, 0)


def run(gate: LogGate, batches: list[list[tuple]]) -> list[tuple[str, int | None]]:
    kept = []
    for batch in batches:
        for m, ok in zip(batch, gate.keep(batch)):
            if ok:
                kept.append((m[0], header_stamp(m[2]) if m[0] != STATUS else None))
    return kept


def test_header_stamp_reads_the_cdr_header() -> None:
    assert header_stamp(encode_joint_state(3 * 10**9 + 7, ["a"], [1.0], [], [])) == 3 * 10**9 + 7
    assert header_stamp(b"\x00\x01") is None


def test_samples_of_an_unlogged_cycle_are_left_out_commands_and_status_kept(gate) -> None:
    # steps: 0 idle (0-10 ms), 1 cycle 1 (10-20), 2 cycle 2 unlogged (20-30), 3 cycle 3 (30-40)
    batch = [status(0, 1)]
    for ms in range(1, 41):
        if ms in (10, 20, 30):
            # the controller changes step after the plant's sample of that period arrived
            batch.append(status(ms // 10, ms * MS + 200_000))
        batch.append(truth(ms))
        batch.append((CMD, FLOAT64_TYPE, encode_float64(100.0), ms * MS + 300_000, 0))
    batch.append(status(3, 41 * MS, state="done"))
    batch.sort(key=lambda m: m[3])           # polls take what has arrived, 7 at a time
    kept = run(gate, [batch[i:i + 7] for i in range(0, len(batch), 7)])
    stamps = [s // MS for t, s in kept if t == TRUTH]
    assert stamps == list(range(1, 21)) + list(range(31, 41))     # periods (start, end]
    assert sum(t == CMD for t, _ in kept) == 40                  # every command
    assert sum(t == STATUS for t, _ in kept) == 5                # every status
    assert gate.dropped == 10
    assert [(a, b) for a, b in gate.windows] == [(-1, 20 * MS), (30 * MS, None)]


def test_a_status_polled_after_the_samples_still_governs_them_by_reception_time(gate) -> None:
    # one poll: the samples' topic was taken before the status, though the status arrived first
    batch = [truth(ms) for ms in range(15, 26)] + [status(1, 1), status(2, 20 * MS + 200_000)]
    kept = run(gate, [batch])
    assert [s // MS for t, s in kept if t == TRUTH] == list(range(15, 21))


def test_batched_accelerometer_samples_go_by_their_stamps_not_their_arrival(gate) -> None:
    batches = [[status(1, 1), truth(19), status(2, 19 * MS + 200_000)],
               # a 50-period burst arrives after the switch: samples up to 19 ms are kept
               [imu(ms / 5.12, 25 * MS) for ms in range(80, 110)]]
    kept = run(gate, batches)
    acc = [s for t, s in kept if t == ACC]
    assert acc and max(acc) <= 19 * MS and len(acc) == sum(ms / 5.12 <= 19.0
                                                           for ms in range(80, 110))


@pytest.mark.parametrize("other", [
    device_status("drive_motor", "interlock: overspeed"),        # a device's trip: no step
    encode_status("gated", 0, "running", "someone_else", {"step": "2", "state": "running"}),
])
def test_only_the_controllers_own_status_switches(gate, other) -> None:
    kept = run(gate, [[status(1, 1), (STATUS, STATUS_TYPE, other, 5 * MS, 0), truth(10)]])
    assert (TRUTH, 10 * MS) in kept and gate.logging


@pytest.mark.parametrize("state, name, logged", [
    ("running", "gated", False), ("aborted", "gated", True), ("done", "gated", True),
    ("running", "another_program", True)])
def test_an_unlogged_step_gates_only_while_this_program_runs_it(gate, state, name, logged) -> None:
    kept = run(gate, [[status(2, 1, state=state, name=name), truth(5)]])
    assert ((TRUTH, 5 * MS) in kept) is logged
    assert gate.foreign == (name != "gated")


@pytest.mark.parametrize("program, gated", [("judder_100_study.yaml", True),
                                            ("judder_3.yaml", False)])
def test_the_launcher_gives_the_recorder_a_program_with_unlogged_cycles(tmp_path, program,
                                                                         gated) -> None:
    from clutch_twin.launcher import launch_plan
    repo = Path(__file__).resolve().parents[1]
    path = repo / "config" / "programs" / program
    plan = launch_plan(repo / "config" / "centrifugal_dyno.yaml", path, record=tmp_path / "bag")
    assert plan.params["controller"]["program"] == str(path)
    assert plan.params["recorder"].get("program") == (str(path) if gated else None)
