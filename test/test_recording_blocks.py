"""BenchRecording's block API (issue 14 item 4): many periods of a topic at once.

A compiled period loop hands the recording numpy blocks (``block``) and applies
the window rule at the end of each (``end_block``).  The bag must be the same,
byte for byte, as the one the same samples written period by period
(``period``/``plates``, as the in-process runner records them) give, whatever
the block sizes: blocks crossing the window boundary, several windows in one
block, periods and blocks mixed, events (commands, status, an e-stop at the
stamp of a period, temperature fields) in between.  Small windows and chunks
make many windows and chunk boundaries fall inside the run.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from clutch_twin.bag.errors import BagError
from clutch_twin.bag.topics import truth_joint_names
from clutch_twin.bag.writer import BagWriter
from clutch_twin.bench.recording import BenchRecording

WET, DRY = ["k1", "k2"], ["k3"]
PACKS = [*WET, *DRY]
JOINTS = truth_joint_names(PACKS)
PLATE_JOINTS = ["piston", "steel_1", "friction_1", "gap_1"]
N = 700                      # device periods
WINDOW = 50
PERIOD_NS = 1_000_000
FAST, PRESSURE, TRUTH_TEMP, IR, STATUS, HEARTBEAT, FIELD = 1, 2, 10, 20, 100, 20, 100
ESTOP_AT = 333               # the e-stop is recorded at the stamp of period 333, before it


@dataclass
class Samples:
    """Synthetic samples of every periodic topic of a run of N periods (random values)."""

    stamps: np.ndarray               # (N + 1,) stamp of period n, stamps[0] = 0
    js: np.ndarray                   # (N + 1, 3 * len(JOINTS))
    plates: np.ndarray               # (N + 1, 3 * len(PLATE_JOINTS))
    speed_torque: np.ndarray         # (N + 1, 2, 2): [input, output] x [speed, torque]
    clamp: np.ndarray                # (N + 1,)
    truth_pressure: np.ndarray       # (N + 1, len(WET))
    sensor_pressure: np.ndarray
    truth_temp: np.ndarray
    ir_temp: np.ndarray
    commands: np.ndarray             # (N + 1, 4)
    field: np.ndarray                # (3, 4) temperature field

    @classmethod
    def random(cls, seed: int) -> Samples:
        rng = np.random.default_rng(seed)
        # stamps as the runner rounds them, with an uneven step now and then
        t = np.cumsum(np.where(rng.random(N + 1) < 0.05, PERIOD_NS + 1, PERIOD_NS))
        stamps = np.concatenate(([0], t[:N])).astype(np.int64)
        js = rng.normal(size=(N + 1, 3 * len(JOINTS))) * 100.0
        js[5, 0] = 1e-310            # a denormal: written as 0.0 by both paths
        commands = np.round(rng.random((N + 1, 4)), 1)     # change now and then
        return cls(stamps, js, rng.normal(size=(N + 1, 3 * len(PLATE_JOINTS))),
                   rng.normal(size=(N + 1, 2, 2)), rng.normal(size=N + 1) * 1e3,
                   rng.random((N + 1, len(WET))) * 2e6, rng.random((N + 1, len(WET))) * 2e6,
                   rng.random((N + 1, len(WET))) * 100, rng.random((N + 1, len(WET))) * 100,
                   commands, rng.random((3, 4)).astype(np.float32))


def new_recording(bag: Path, storage: str) -> BenchRecording:
    writer = BagWriter(bag, storage=storage, chunk_size=20_000) if storage == "mcap" \
        else BagWriter(bag, storage=storage)
    rec = BenchRecording(writer, PACKS, JOINTS, window=WINDOW, actuated=DRY)
    rec.add_plates("k1", PLATE_JOINTS)
    return rec


def events(rec: BenchRecording, s: Samples, n: int, last: dict[str, float]) -> None:
    """What the controller side records at iteration n (stamp of period n), as the runner."""
    stamp = int(s.stamps[n])
    heartbeat = n % HEARTBEAT == 0
    names = ["valve/k1/command", "valve/k2/command", "actuator/k3/command", "motor/speed_command"]
    for rel, v in zip(names, s.commands[n].tolist()):
        if heartbeat or last.get(rel) != v:
            rec.command(rel, stamp, v)
            last[rel] = v
    if n % STATUS == 0 or n == ESTOP_AT:
        rec.status(stamp, "prog", "aborted" if n >= ESTOP_AT else "running", n // 100,
                   f"step {n // 100}", "")
    if n + 1 == ESTOP_AT:
        rec.estop(int(s.stamps[n + 1]), True)          # at the stamp of the next period


def period(rec: BenchRecording, s: Samples, n: int) -> None:
    """Period n through period() / plates(), as the in-process runner records it."""
    nj = len(JOINTS)
    truth = SimpleNamespace(position=s.js[n, :nj].tolist(), velocity=s.js[n, nj:2 * nj].tolist(),
                            effort=s.js[n, 2 * nj:].tolist(),
                            temperature=dict(zip(WET, s.truth_temp[n].tolist())))
    readings = SimpleNamespace(
        speed={"input": float(s.speed_torque[n, 0, 0]), "output": float(s.speed_torque[n, 1, 0])},
        torque={"input": float(s.speed_torque[n, 0, 1]), "output": float(s.speed_torque[n, 1, 1])},
        clamp_load={"k3": float(s.clamp[n])},
        pressure=dict(zip(WET, s.sensor_pressure[n].tolist())),
        temperature=dict(zip(WET, s.ir_temp[n].tolist())))
    stamp = int(s.stamps[n])
    rec.period(stamp, truth, readings, s.truth_pressure[n].tolist(), n % FAST == 0,
               n % PRESSURE == 0, n % TRUTH_TEMP == 0, n % IR == 0)
    npj = len(PLATE_JOINTS)
    rec.plates(stamp, "k1", s.plates[n, :npj].tolist(), s.plates[n, npj:2 * npj].tolist(),
               s.plates[n, 2 * npj:].tolist())
    if n % FIELD == 0:
        rec.temperature_field(stamp, "k1", s.field)


def blocks(rec: BenchRecording, s: Samples, a: int, b: int) -> None:
    """Periods a..b-1 through block(), one call per topic."""
    idx = np.arange(a, b)
    st = s.stamps

    def put(rel: str, every: int, values: np.ndarray) -> None:
        due = idx[idx % every == 0]
        rec.block(rel, st[due], values[due])
    zeros = np.zeros((N + 1, 1))
    rec.block("truth/joint_states", st[idx], s.js[idx])
    rec.block("truth/plates/k1", st[idx], s.plates[idx])
    for j, k in enumerate(WET):
        put(f"truth/pressure/{k}", 1, np.hstack([s.truth_pressure[:, j:j + 1], zeros]))
        put(f"sensors/pressure/{k}", PRESSURE, np.hstack([s.sensor_pressure[:, j:j + 1], zeros]))
        put(f"truth/temperature/{k}", TRUTH_TEMP, np.hstack([s.truth_temp[:, j:j + 1], zeros]))
        put(f"sensors/temperature/{k}", IR, np.hstack([s.ir_temp[:, j:j + 1], zeros]))
    put("sensors/torque_speed/input", FAST, s.speed_torque[:, 0, :])
    put("sensors/torque_speed/output", FAST, s.speed_torque[:, 1, :])
    put("sensors/clamp_load/k3", FAST, s.clamp[:, None])
    for n in idx[idx % FIELD == 0].tolist():
        rec.temperature_field(int(st[n]), "k1", s.field)


def record(bag: Path, storage: str, s: Samples, plan: list[tuple[int, int, str]] | None
           ) -> Path:
    """Record the run period by period (``plan`` None, the runner's order: the events of
    iteration n, then period n + 1), or by the ``plan``: periods ``a..b-1`` as
    ``"periods"`` (period() calls, the runner's order), ``"events_first"`` (the
    block's events, end_block, then the blocks) or ``"blocks_first"`` (the events
    at the stamp before the block, end_block, the blocks, then the block's events)."""
    rec = new_recording(bag, storage)
    record_into(rec, s, plan)
    rec.flush()
    rec.writer.close()
    return bag


def record_into(rec, s: Samples, plan: list[tuple[int, int, str]] | None) -> None:
    """The calls of :func:`record` on ``rec`` (a BenchRecording or a stand-in with its methods)."""
    last: dict[str, float] = {}
    if plan is None:
        for n in range(N):
            events(rec, s, n, last)
            period(rec, s, n + 1)
    else:
        for a, b, how in plan:
            if how == "periods":
                for n in range(a, b):
                    events(rec, s, n - 1, last)
                    period(rec, s, n)
            elif how == "events_first":
                for n in range(a - 1, b - 1):
                    events(rec, s, n, last)
                rec.end_block(int(s.stamps[a]))
                blocks(rec, s, a, b)
            else:
                events(rec, s, a - 1, last)
                rec.end_block(int(s.stamps[a]))
                blocks(rec, s, a, b)
                for n in range(a, b - 1):
                    events(rec, s, n, last)


def random_plan(seed: int, max_block: int) -> list[tuple[int, int, str]]:
    rng = np.random.default_rng(seed)
    plan, a = [], 1
    while a <= N:
        b = min(N + 1, a + int(rng.integers(1, max_block + 1)))
        plan.append((a, b, str(rng.choice(["periods", "events_first", "blocks_first"]))))
        a = b
    return plan


def contents(bag: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(bag.iterdir())}


@pytest.fixture(scope="module")
def samples() -> Samples:
    return Samples.random(7)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
@pytest.mark.parametrize("plan_seed, max_block", [
    (1, 7),          # small blocks, mixed with periods
    (2, 60),         # blocks about the window size, crossing its boundary
    (3, 180),        # several windows in one block
    (4, N),          # few large blocks
], ids=["small", "window_sized", "several_windows", "large"])
def test_blocks_give_the_bag_periods_give_byte_for_byte(tmp_path, samples, storage, plan_seed,
                                                         max_block):
    plan = random_plan(plan_seed, max_block)
    assert any(how != "periods" for _, _, how in plan)
    reference = contents(record(tmp_path / "periods", storage, samples, None))
    assert set(reference) == {"metadata.yaml", f"periods_0.{'mcap' if storage == 'mcap' else 'db3'}"}
    got = contents(record(tmp_path / "blocks" / "periods", storage, samples, plan))
    assert got == reference


def test_whole_run_in_one_block_equals_periods(tmp_path, samples):
    reference = contents(record(tmp_path / "a" / "bag", "mcap", samples, None))
    got = contents(record(tmp_path / "b" / "bag", "mcap", samples, [(1, N + 1, "events_first")]))
    assert got == reference


def test_blocks_cross_windows_and_chunks_in_the_reference(tmp_path, samples):
    """The comparison means something: the run spans many windows and mcap chunks, and
    the e-stop at the stamp of a period is written after that period's other topics."""
    from test_bag_log_time_order import assert_log_time_order, file_order

    bag = record(tmp_path / "bag", "mcap", samples, random_plan(2, 60))
    rows = file_order(bag)
    assert_log_time_order(rows)
    assert N // WINDOW >= 10
    from mcap.reader import make_reader
    with next(bag.glob("*.mcap")).open("rb") as f:
        assert len(make_reader(f).get_summary().chunk_indexes) >= 5
    t_estop = int(samples.stamps[ESTOP_AT])
    at = {topic for t, _, topic, _ in rows if t == t_estop}
    assert {"/bench/estop", "/bench/truth/joint_states", "/bench/truth/plates/k1"} <= at
    assert sum(1 for _, _, topic, _ in rows if topic == "/bench/truth/joint_states") == N


def test_a_block_of_an_unknown_topic_or_shape_is_refused(tmp_path):
    rec = new_recording(tmp_path / "bag", "mcap")
    with pytest.raises(BagError, match="'truth/nothing' is not a periodic topic"):
        rec.block("truth/nothing", np.array([1]), np.zeros((1, 2)))
    with pytest.raises(BagError, match=r"truth/pressure/k1 needs values of shape \(2, 2\)"):
        rec.block("truth/pressure/k1", np.array([1, 2]), np.zeros((2, 3)))
    rec.writer.abort()


def test_end_block_after_the_next_period_was_recorded_is_refused(tmp_path, samples):
    rec = new_recording(tmp_path / "bag", "mcap")
    idx = np.arange(1, WINDOW + 5)
    rec.block("truth/joint_states", samples.stamps[idx], samples.js[idx])
    with pytest.raises(BagError, match="the next period must not be recorded yet"):
        rec.end_block(int(samples.stamps[WINDOW]))
    rec.writer.abort()
