"""What ``/diagnostics`` says beyond overruns (issue 9, item 4): sensor saturation and the
recorder's possible drops.  Nodes are built in this process on an own context; the reports
are read from ``diagnostic_report()``, the content each 1 Hz / on-change message carries."""
from __future__ import annotations

import time
from pathlib import Path

import pytest
from std_msgs.msg import Float64

from clutch_twin.nodes.common import reliable_qos
from clutch_twin.nodes.table import build_nodes
from rosutil import REPO, ros_context, wait_until

HMCVT = REPO / "config" / "hmcvt.yaml"


@pytest.mark.parametrize("exe, channel", [
    ("pressure_sensor", "pressure/k1"),
    ("temperature_sensor", "temperature/k2"),
    ("torque_speed_sensor", "output_shaft/torque"),
])
def test_a_saturated_sensor_channel_is_reported_on_diagnostics(ros_domain, exe, channel):
    with ros_context(ros_domain) as context:
        (node,) = build_nodes(HMCVT, context, executables=[exe])
        try:
            level, message, values, counters = node.diagnostic_report()
            assert values["saturated"] == "" and level == "OK", (level, message)
            assert values[f"count.saturated.{channel}"] == 0
            ch = node.sensor_channels()[channel]
            ch.saturated, ch.saturation_count = True, 7       # as an out-of-range reading sets
            level, message, values, counters = node.diagnostic_report()
            assert level == "WARN" and message == f"sensor saturated: {channel}"
            assert values["saturated"] == channel
            # the count is a counter (no publish per reading), the saturated list a state
            assert values[f"count.saturated.{channel}"] == 7
            assert f"count.saturated.{channel}" in counters and "saturated" not in counters
        finally:
            node.destroy_node()


def test_the_recorder_reports_a_queue_it_found_full(ros_domain, tmp_path: Path):
    with ros_context(ros_domain) as context:
        (rec,) = build_nodes(HMCVT, context, executables=["recorder"], overrides={
            "recorder": {"output": str(tmp_path / "bag"), "topics": ["/bench/burst"]}})
        import rclpy
        pub_node = rclpy.create_node("burst", context=context, namespace="/bench")
        try:
            # not spun: nothing polls but this test (the timers never run)
            rec._subscribe("/bench/burst", "std_msgs/msg/Float64", reliable_qos(1000))
            pub = pub_node.create_publisher(Float64, "/bench/burst", reliable_qos(5000))
            assert wait_until(lambda: pub.get_subscription_count() >= 1, 20.0)
            assert rec.poll() == 0 and rec._diagnostic_report()[0] == "OK"
            for i in range(1500):                             # more than the queue holds
                pub.publish(Float64(data=float(i)))
            time.sleep(1.0)
            assert rec.poll() >= 1000
            level, message, values, _ = rec._diagnostic_report()
            assert level == "WARN" and "queue full" in message and "/bench/burst" in message
            assert values["queue_full"] == 1 and values["queue_full./bench/burst"] == 1
        finally:
            pub_node.destroy_node()
            rec.destroy_node()
