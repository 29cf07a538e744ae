"""Plate-stack truth of the DDS ``clutch_plant``: ``truth/plates/<k>`` and ``truth/temperature_field/<k>``.

For every element of the plant with a resolved plate stack (a ``stacked_wet_pack``,
recognised by its ``plate_joints()``; published from ``plate_joint_lists()``, the same
values built once per integrated stack step) the plant publishes, exactly as the
in-process runner writes them (:mod:`clutch_twin.bench.recording`; names, types
and rates from :func:`clutch_twin.bag.topics.plate_topics`):

* ``truth/plates/<k>`` (sensor_msgs/JointState, every device period): joints
  ``piston``, ``steel_i``/``friction_i``, ``gap_i``, ``contact_i`` (layout in
  :func:`~clutch_twin.bag.topics.plate_topics`);
* ``truth/temperature_field/<k>`` (sensor_msgs/Image, encoding ``32FC1``,
  ``frame_id`` = ``<k>``, rows = radial cells from the inner radius, columns =
  axial cells, degC) at 10 Hz: every 100th period of 1 ms counted from the bench
  start, so the snapshots are those of the in-process bag.

Both use the ``bench`` QoS of every periodic truth publisher and are published
as serialized CDR (the bag encoders), stamped with the plant time.  No physics here.
"""
from __future__ import annotations

from typing import Any

from clutch_twin.bag.messages import JointStateEncoder, encode_image_32fc1
from clutch_twin.bag.topics import IMAGE_TYPE, JOINT_STATE_TYPE, plate_topics

__all__ = ["PlateTruth", "stacked_elements"]


def stacked_elements(elements: dict[str, Any]) -> list[tuple[str, Any]]:
    """``(name, element)`` of every element with a resolved plate stack, in declared order."""
    return [(k, el) for k, el in elements.items() if hasattr(el, "plate_joints")]


class PlateTruth:
    """Publishers and encoders of the plate topics of one plant node (empty if no stack)."""

    def __init__(self, node: Any, elements: dict[str, Any], period: float, qos: Any) -> None:
        from clutch_twin.nodes.common import message_class

        self._packs = []
        rates = {}
        for k, el in stacked_elements(elements):
            pubs = {}
            for spec in plate_topics([k]):
                cls = message_class(spec.msgtype)
                pubs[spec.msgtype] = node.create_publisher(cls, spec.name, qos)
                rates[spec.msgtype] = spec.rate_hz
            enc = JointStateEncoder(list(el.plate_joints()[0]))
            self._packs.append((k, el, enc, pubs[JOINT_STATE_TYPE], pubs[IMAGE_TYPE]))
        field_rate = rates.get(IMAGE_TYPE, 10.0)
        self.field_every = max(1, int(round(1.0 / (field_rate * period))))
        self._stepped = 0

    def __bool__(self) -> bool:
        return bool(self._packs)

    @property
    def packs(self) -> list[str]:
        """Names of the packs whose plate topics are published."""
        return [p[0] for p in self._packs]

    def publish(self, stamp_ns: int, index: int, stepped: bool) -> None:
        """Publish the plate state of period ``index`` (``stepped``: the model advanced in it).

        The field goes out on every ``field_every``-th period counted from the bench
        start, as the in-process runner writes it (before the start: of ``index``).
        """
        if stepped:
            self._stepped += 1
        field = (self._stepped if self._stepped else index) % self.field_every == 0
        for k, el, enc, plates_pub, field_pub in self._packs:
            pos, vel, eff = el.plate_joint_lists()
            plates_pub.publish(enc.encode(stamp_ns, pos, vel, eff))
            if field:
                field_pub.publish(encode_image_32fc1(stamp_ns, el.temperature_field(), k))
