"""A plain rclpy controller taking part in the lockstep handshake (no clutch_twin import).

The example of README "Time modes": what an external controller does to join
``clutch-twin launch --lockstep --no-controller --lockstep-join NAME`` (protocol:
``clutch_twin/nodes/lockstep.py``).  It runs a fixed engagement: the spin-up
commands (motor 230.38 rad/s, brake 0 A, valves 0), then at ``--switch`` s
valve k1 on and brake 0.14 A, and reports the program done at ``--end`` s --
the commands ``config/programs``-style program ``test_ros_lockstep.PROGRAM``
gives, period for period.  Its own times are ``(k - 1) * device_period`` at
its k-th period after the start (the first period it only reports: the
bench's start).

    python test/lockstep_controller.py [--name ext_controller] [--period 0.001]
        [--switch 0.05] [--end 0.30] [--wait-for recorder]

Each period ``t_k`` it waits for ``bench_clock``'s ``done t_k`` and for the
``torque_speed_sensor``'s ``done t_k`` (it reads the shaft sensors of the
same period) with every message that report counts, then publishes its
commands and reports ``done t_k`` with its own cumulative message counts.
After its end it reports ``HOLD_AFTER_END`` periods more and then none: the
bench holds (every device waits for this participant), and the launcher, which
ends the run on the ``controller/status`` done, stops devices that are idle.
"""
from __future__ import annotations

import argparse
import sys

import rclpy
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

NS = "/bench"
SENSOR = "torque_speed_sensor"            # producer of the topics read (same period)
SENSOR_TOPICS = [f"{NS}/sensors/torque_speed/input", f"{NS}/sensors/torque_speed/output"]
COMMANDS = [f"{NS}/valve/k1/command", f"{NS}/valve/k2/command", f"{NS}/motor/speed_command",
            f"{NS}/brake/current_command"]
HEARTBEAT_PERIODS = 20                    # all commands at least every 20 ms (the watchdog)
HOLD_AFTER_END = 5                        # periods reported after the end, then none


def _qos(depth: int, latched: bool = False) -> QoSProfile:
    return QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                      depth=depth, durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                      else DurabilityPolicy.VOLATILE)


class LockstepController:
    def __init__(self, node, period: float, switch: float, end: float,
                 wait_for: list[str]) -> None:
        self.node = node
        self.wait_for = set(wait_for)
        self.period_ns = round(period * 1e9)
        self.switch, self.end = switch, end
        self.clock_ns = 0              # bench_clock's last announced period
        self.start_ns: int | None = None
        self.k = 0                     # periods run since the start
        self.sent = {t: 0 for t in COMMANDS}
        self.received = {t: 0 for t in SENSOR_TOPICS}
        self.reports: dict[int, dict[str, int]] = {}
        self.speed = {t: float("nan") for t in SENSOR_TOPICS}
        self.last: dict[str, float] = {}
        self.done = False
        # after the end it reports a few periods more, then stops: the bench holds its last
        # period (the launcher stops the devices of a held bench at once)
        self.last_period = round(end / period) + 1 + HOLD_AFTER_END
        hs = _qos(1000)
        self.hs_pub = node.create_publisher(DiagnosticStatus, f"{NS}/internal/lockstep/"
                                            f"{node.get_name()}", hs)
        self.cmd_pubs = {t: node.create_publisher(Float64, t, _qos(10)) for t in COMMANDS}
        self.status_pub = node.create_publisher(DiagnosticStatus, f"{NS}/controller/status",
                                                _qos(10, latched=True))
        self.subs = [node.create_subscription(DiagnosticStatus,
                                              f"{NS}/internal/lockstep/bench_clock",
                                              self.on_clock, hs),
                     node.create_subscription(DiagnosticStatus,
                                              f"{NS}/internal/lockstep/{SENSOR}",
                                              self.on_sensor_report, hs)]
        for topic in SENSOR_TOPICS:
            self.subs.append(node.create_subscription(
                JointState, topic, lambda m, t=topic: self.on_sensor(t, m), _qos(1000)))

    # ------------------------------------------------------------ handshake
    def matched(self) -> bool:
        """Ready to join: every input and handshake topic matched, every command topic
        subscribed by the ``wait_for`` nodes (the recorder: the bag holds the first period)
        and matched with every subscription in the graph."""
        if not all(s.get_publisher_count() >= 1 for s in self.subs):
            return False
        for topic, pub in self.cmd_pubs.items():
            infos = self.node.get_subscriptions_info_by_topic(topic)
            names = {i.node_name for i in infos if i.node_namespace == NS}
            if not self.wait_for <= names or pub.get_subscription_count() < len(infos):
                return False
        return True

    def on_clock(self, msg: DiagnosticStatus) -> None:
        kind, _, number = msg.message.partition(" ")
        if kind == "join" and self.start_ns is None and self.matched():
            self.report("ready", int(number), {"producers": SENSOR})
        elif kind == "done":
            self.clock_ns = max(self.clock_ns, int(number))
            self.poke()

    def on_sensor_report(self, msg: DiagnosticStatus) -> None:
        kind, _, number = msg.message.partition(" ")
        if kind == "done":
            self.reports[int(number)] = {kv.key: int(kv.value) for kv in msg.values}
            self.poke()

    def on_sensor(self, topic: str, msg: JointState) -> None:
        self.received[topic] += 1
        self.speed[topic] = msg.velocity[0]
        self.poke()

    def report(self, kind: str, number: int, values: dict[str, object]) -> None:
        self.hs_pub.publish(DiagnosticStatus(
            name="lockstep", hardware_id=self.node.get_name(), message=f"{kind} {number}",
            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()]))

    def ready(self, t_ns: int) -> bool:
        counts = self.reports.get(t_ns)
        return (self.clock_ns >= t_ns and counts is not None
                and all(self.received[t] >= n for t, n in counts.items() if t in self.received))

    def poke(self) -> None:
        if self.start_ns is None:
            if self.clock_ns <= 0:
                return
            self.start_ns = self.clock_ns          # the start: report it, nothing to run
            self.report("done", self.start_ns, self.sent)
        while self.k < self.last_period and self.ready(self.start_ns + (self.k + 1) * self.period_ns):
            self.k += 1
            self.run_period()
            self.report("done", self.start_ns + self.k * self.period_ns, self.sent)

    # ------------------------------------------------------------ control
    def run_period(self) -> None:
        t = (self.k - 1) * self.period_ns / 1e9            # program time of this period
        engaged = t >= self.switch - 1e-9
        commands = {COMMANDS[0]: 1.0 if engaged else 0.0, COMMANDS[1]: 0.0,
                    COMMANDS[2]: 230.38, COMMANDS[3]: 0.14 if engaged else 0.0}
        if self.done:
            return                                         # after the end: hold, send nothing
        beat = (self.k - 1) % HEARTBEAT_PERIODS == 0
        for topic, value in commands.items():
            if beat or self.last.get(topic) != value:
                self.cmd_pubs[topic].publish(Float64(data=value))
                self.sent[topic] += 1
                self.last[topic] = value
        if self.k == 1 or t >= self.end - 1e-9:
            self.done = t >= self.end - 1e-9
            state = "done" if self.done else "running"
            self.status_pub.publish(DiagnosticStatus(
                name="external_engage", hardware_id=self.node.get_name(), message=state,
                values=[KeyValue(key="state", value=state), KeyValue(key="reason", value=""),
                        KeyValue(key="step", value="0"), KeyValue(key="step_name", value="")]))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--name", default="ext_controller")
    ap.add_argument("--period", type=float, default=1e-3, help="device period [s]")
    ap.add_argument("--switch", type=float, default=0.05, help="valve k1 on at [s]")
    ap.add_argument("--end", type=float, default=0.30, help="program done at [s]")
    ap.add_argument("--wait-for", action="append", default=None, metavar="NODE",
                    help="join only once NODE subscribes the command topics (default: "
                         "recorder; repeatable)")
    args = ap.parse_args(argv)
    rclpy.init()
    node = rclpy.create_node(args.name, namespace=NS)
    LockstepController(node, args.period, args.switch, args.end,
                       ["recorder"] if args.wait_for is None else args.wait_for)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    node.get_logger().info("waiting for bench_clock's join rounds")
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
