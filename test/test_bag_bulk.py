"""Block serialization (clutch_twin.bag.bulk) and BagWriter.write_block."""
from __future__ import annotations

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from clutch_twin.bag.bulk import FixedLayout
from clutch_twin.bag.messages import JointStateEncoder, encode_fluid_pressure, encode_temperature
from clutch_twin.bag.writer import BagWriter

NAMES = ["motor", "input_shaft", "output_shaft", "brake", "k1", "k2"]


def _joint_layout():
    enc = JointStateEncoder(NAMES)
    n = len(NAMES)
    return FixedLayout(lambda t, v: enc.encode(t, v[:n], v[n:2 * n], v[2 * n:]), 3 * n), \
        lambda t, v: enc.encode(t, v[:n], v[n:2 * n], v[2 * n:])


@pytest.mark.parametrize("kind", ["joint_state", "fluid_pressure", "temperature"])
def test_block_encoding_is_byte_identical_to_the_scalar_encoders(kind):
    rng = np.random.default_rng(3)
    if kind == "joint_state":
        layout, scalar = _joint_layout()
    elif kind == "fluid_pressure":
        scalar = lambda t, v: encode_fluid_pressure(t, v[0], v[1])  # noqa: E731
        layout = FixedLayout(scalar, 2)
    else:
        scalar = lambda t, v: encode_temperature(t, v[0], v[1])  # noqa: E731
        layout = FixedLayout(scalar, 2)
    stamps = np.array([0, 1, 999_999_999, 1_000_000_000, 1_734_000_000_123_456_789], dtype=np.int64)
    values = rng.normal(size=(len(stamps), layout.n_values)) * 1e3
    values[0, 0] = -0.0
    rows = layout.encode_many(stamps, values)
    for i, t in enumerate(stamps.tolist()):
        assert rows[i].tobytes() == scalar(t, values[i].tolist())


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_write_block_equals_single_writes(tmp_path, storage):
    layout, scalar = _joint_layout()
    stamps = np.arange(1, 2001, dtype=np.int64) * 1_000_000
    values = np.random.default_rng(1).normal(size=(len(stamps), layout.n_values))
    with BagWriter(tmp_path / "block", storage=storage) as w:
        h = w.add_topic("/bench/truth/joint_states", "sensor_msgs/msg/JointState")
        w.write_block(h, stamps[:1500], layout.encode_many(stamps[:1500], values[:1500]))
        w.write_block(h, stamps[1500:], layout.encode_many(stamps[1500:], values[1500:]))
    with AnyReader([tmp_path / "block"]) as reader:
        got = [(t, raw) for _, t, raw in reader.messages()]
    assert [t for t, _ in got] == stamps.tolist()
    assert all(raw == scalar(t, values[i].tolist()) for i, (t, raw) in enumerate(got))


def test_write_block_rejects_mismatched_shapes(tmp_path):
    from clutch_twin.bag.writer import BagError
    with BagWriter(tmp_path / "b") as w:
        h = w.add_topic("/x", "std_msgs/msg/Float64")
        with pytest.raises(BagError, match="uint8 payloads"):
            w.write_block(h, [1, 2], np.zeros((3, 12), dtype=np.uint8))
        w.abort()
