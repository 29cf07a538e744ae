"""WrenchStamped CDR encoder: byte-identical to rosbags, round trip."""
from __future__ import annotations

import pytest

from clutch_twin.bag.messages import CdrError
from clutch_twin.bag.wrench import WRENCH_STAMPED_TYPE, decode_wrench_stamped, encode_wrench_stamped
from clutch_twin.bag.writer import default_typestore


@pytest.mark.parametrize("frame_id", ["", "c1", "clamp_load_c1", "abc"])
@pytest.mark.parametrize("stamp_ns", [0, 1_500_000_123, 7 * 10 ** 9 + 999_999_999])
def test_encoding_is_byte_identical_to_rosbags(frame_id: str, stamp_ns: int) -> None:
    ts = default_typestore()
    T = ts.types
    msg = T[WRENCH_STAMPED_TYPE](
        T["std_msgs/msg/Header"](T["builtin_interfaces/msg/Time"](stamp_ns // 10 ** 9, stamp_ns % 10 ** 9),
                                 frame_id),
        T["geometry_msgs/msg/Wrench"](T["geometry_msgs/msg/Vector3"](1.0, -2.5, 3900.0),
                                      T["geometry_msgs/msg/Vector3"](0.1, 0.2, 359.0)))
    ours = encode_wrench_stamped(stamp_ns, (1.0, -2.5, 3900.0), (0.1, 0.2, 359.0), frame_id)
    assert ours == bytes(ts.serialize_cdr(msg, WRENCH_STAMPED_TYPE))
    assert decode_wrench_stamped(ours) == (stamp_ns, (1.0, -2.5, 3900.0), (0.1, 0.2, 359.0))


def test_bad_input_raises_cdr_error() -> None:
    with pytest.raises(CdrError, match="WrenchStamped"):
        decode_wrench_stamped(b"\x00\x01\x00\x00\x01")
    with pytest.raises(CdrError, match="WrenchStamped"):
        encode_wrench_stamped(2 ** 80, (0.0, 0.0, 1.0))
