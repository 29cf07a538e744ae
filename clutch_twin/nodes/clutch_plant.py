"""Node ``clutch_plant``: the bench's driveline network and plate temperatures (``Drivetrain``).

The network comes from the node's parameters exactly as ``clutch-twin run`` reads
it (:func:`clutch_twin.bench.config_model.plant_config`): every parameter
``NAME.KEY`` of an element with ``NAME.type`` (or the legacy two-node form).

Holds the latest value of each internal input -- ``internal/clamp_force``
(clamp force per pack [N], from the solenoid valve or, for a dry clutch, the
``clutch_actuator``), ``internal/motor_torque`` [N·m] and
``internal/brake_torque`` [N·m] (wiring doc), and on the centrifugal dyno
``internal/load_torque`` [N·m] (the ``load_torque`` channel, :mod:`.load_motor`) -- and,
on a timer on its ROS
clock, advances the plant by every whole device period elapsed (physics
substeps inside ``Drivetrain.step``; a late tick catches up every elapsed
period and counts the overrun, wiring doc).  After each period it
publishes ``truth/joint_states`` (sensor_msgs/JointState: ``motor``,
one joint per network inertia, then one per clutch, velocity = slip,
effort = friction torque, in the declared order) and, at 100 Hz, ``truth/temperature/<k>``
(sensor_msgs/Temperature [°C]; also of any other element with a temperature,
e.g. the dyno's shoe clutch; not a dry disc), stamped with the plant time; a pack with a
resolved plate stack also ``truth/plates/<k>`` (every period) and
``truth/temperature_field/<k>`` (10 Hz, :mod:`clutch_twin.nodes.plate_truth`).  At start it
publishes ``internal/bench_info`` once, latched (packs, ratios, device
period).  Until the bench starts (the first command or a status running,
wiring doc) the plant holds its initial state.  Interlocks: plate
over-temperature and over-speed (wiring doc).  The plant hosts the e-stop
latch (``estop`` relayed on ``internal/estop``, :mod:`clutch_twin.nodes.safety`).
Parameters: ``/**`` common ones,
:class:`~clutch_twin.physics.drivetrain.PlantParams` (top level) and the network's
elements (``NAME.*``, declared from the params file as given).
"""
from __future__ import annotations

import dataclasses
from typing import Any, Sequence

from diagnostic_msgs.msg import DiagnosticStatus
from sensor_msgs.msg import JointState, Temperature

from clutch_twin.bag.messages import CdrError, JointStateEncoder, encode_temperature
from clutch_twin.nodes.common import (
    BENCH_QOS, NodeParamError, run_node)
from clutch_twin.nodes.wiring import (
    BENCH_INFO, BRAKE_TORQUE, CLAMP_FORCE, INFO_QOS, LATEST_QOS, MOTOR_TORQUE, TRUTH_JOINTS,
    LOAD_TORQUE,
    BenchNode, JointField, JointStateDecoder, PeriodSchedule, bench_info_status, truth_temperature)
from clutch_twin.bench.config_model import CommonParams, plant_config
from clutch_twin.bench.network import check_bindings
from clutch_twin.bench.safety import plant_interlock
from clutch_twin.nodes.lockstep import LockstepParams
from clutch_twin.nodes.plate_truth import PlateTruth
from clutch_twin.config import ConfigError
from clutch_twin.physics.drivetrain import Drivetrain, PlantParams
from clutch_twin.physics.params import ParamError

NODE_NAME = "clutch_plant"
#: parameters rclpy itself declares
_ROS_OWN = {"use_sim_time", "start_type_description_service"}
#: common (``/**``) parameters of the centrifugal dyno (bench.centrifugal.DynoCommon), not the plant's
_DYNO_COMMON = {"bench", "record_accelerometers"}
TRUTH_TEMPERATURE_RATE = 100.0  # Hz (DESIGN §3)


class ClutchPlant(BenchNode):
    """The drivetrain plant, advanced with the node clock; the source of the truth topics."""

    same_period_inputs = ("internal/",)   # lockstep: the valve, drive and brake of this period

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        own = self._declare_plant_parameters()
        try:
            self.params, self.network, self.pack_params, _ = plant_config(
                own, self.packs, file=f"{self.get_name()} parameters")
            check_bindings(self.network, file=f"{self.get_name()} parameters", devices=None,
                           clamp=self.packs)
        except ConfigError as exc:
            raise NodeParamError(exc.key.removeprefix("clutch_plant."), exc.reason) from None
        try:
            self.params.substeps(self.period)
        except ParamError as exc:
            raise NodeParamError("device_period", exc.reason) from None
        self.plant = Drivetrain(self.params, self.network, self.period)
        self.truth = self.plant.truth()
        self.motor_torque = 0.0
        self.brake_torque = 0.0
        self.clamp_force = {k: 0.0 for k in self.packs}
        # the dynamometer's load motor (internal/load_torque), if the network binds it
        self.inputs: dict[str, float] | None = (
            {"load_torque": 0.0} if "load_torque" in self.network.bindings() else None)
        self.schedule = PeriodSchedule(self.period)
        self._temp_every = max(1, int(round(1.0 / (TRUTH_TEMPERATURE_RATE * self.period))))
        self._truth_enc = JointStateEncoder(self.truth.names)
        self._truth_pub = self.create_publisher(JointState, TRUTH_JOINTS, BENCH_QOS)
        heated = [*(k for k in self.packs if k in self.truth.temperature),     # dry disc: none
                  *(k for k in self.truth.temperature if k not in self.packs)]
        self._temp_pubs = [(k, self.create_publisher(Temperature, truth_temperature(k),
                                                     BENCH_QOS)) for k in heated]
        self._info_pub = self.create_publisher(DiagnosticStatus, BENCH_INFO, INFO_QOS)
        self._plates = PlateTruth(self, self.plant.elements, self.period, BENCH_QOS)
        self.enable_trips()
        self._forces = JointStateDecoder()
        self._motor = JointField("motor", "effort")
        self._brake = JointField("brake", "effort")
        bound = self.network.bindings()
        if self.packs:      # (lockstep waits for a producer of every internal input subscribed)
            self.subscribe(JointState, CLAMP_FORCE, self._on_clamp_force, LATEST_QOS, raw=True)
        self.subscribe(JointState, MOTOR_TORQUE, self._on_motor_torque, LATEST_QOS, raw=True)
        if "brake_torque" in bound:    # the dry rig and the dyno have no brake
            self.subscribe(JointState, BRAKE_TORQUE, self._on_brake_torque, LATEST_QOS, raw=True)
        if self.inputs is not None:
            self._load = JointField("load", "effort")
            self.subscribe(JointState, LOAD_TORQUE, self._on_load_torque, LATEST_QOS, raw=True)
        self.follow_commands([])
        self.host_estop_latch()
        self.subscribe_estop()
        self._info_pub.publish(bench_info_status(
            self.packs, {k: float(getattr(self.network.friction(k).params, "ratio", 1.0))
                         for k in self.packs}, self.period, self.get_name(),
            channels={c.params["input"]: c.params["at"] for c in self.network.connections
                      if c.type == "torque"}))
        self._timer = self.period_timer(self._tick)
        self.announce(f"{self.plant.substeps} physics substeps per period")

    def _declare_plant_parameters(self) -> dict[str, Any]:
        """This node's own parameters from the params file, in file order (declared as given)."""
        skip = ({f.name for f in dataclasses.fields(CommonParams)}
                | {f.name for f in dataclasses.fields(LockstepParams)} | _ROS_OWN | _DYNO_COMMON)
        own: dict[str, Any] = {}
        for name, p in self._parameter_overrides.items():
            if name in skip or name.startswith("qos_overrides.") or self.has_parameter(name):
                continue                # the node base's own (common, lockstep, ...) parameters
            if not self.has_parameter(name):
                self.declare_parameter(name, p.value)
            own[name] = self.get_parameter(name).value
        return own

    # ------------------------------------------------------------ callbacks
    def _on_clamp_force(self, raw: bytes) -> None:
        try:
            _, names, _, _, effort = self._forces.decode(raw)
        except CdrError as exc:
            self.rejector.reject(CLAMP_FORCE, str(exc))
            return
        forces = self.clamp_force
        for name, f in zip(names, effort):
            if name in forces and self.rejector.accept(CLAMP_FORCE, f, 0.0):
                forces[name] = f

    def _on_motor_torque(self, raw: bytes) -> None:
        try:
            _, tm = self._motor.read(raw)
        except (CdrError, KeyError) as exc:
            self.rejector.reject(MOTOR_TORQUE, str(exc))
            return
        if self.rejector.accept(MOTOR_TORQUE, tm):
            self.motor_torque = tm

    def _on_brake_torque(self, raw: bytes) -> None:
        try:
            _, tb = self._brake.read(raw)
        except (CdrError, KeyError) as exc:
            self.rejector.reject(BRAKE_TORQUE, str(exc))
            return
        if self.rejector.accept(BRAKE_TORQUE, tb, 0.0):
            self.brake_torque = tb

    def _on_load_torque(self, raw: bytes) -> None:
        try:
            _, tl = self._load.read(raw)
        except (CdrError, KeyError) as exc:
            self.rejector.reject(LOAD_TORQUE, str(exc))
            return
        if self.rejector.accept(LOAD_TORQUE, tl):
            self.inputs["load_torque"] = tl

    def on_estop(self, active: bool) -> None:
        if active:
            self.motor_torque = 0.0
            self.plant.estop_state()

    def _tick(self) -> None:
        sched = self.schedule
        n = sched.due(self.now_ns())
        plant, params, forces = self.plant, self.params, self.clamp_force
        publish, encode = self._truth_pub.publish, self._truth_enc.encode
        for _ in range(n):
            stamp = sched.next_stamp()
            if self.bench_started:
                tm = self.motor_torque
                if self.estopped and tm > 0.0:
                    tm = 0.0
                plant.step(tm, self.brake_torque, forces, self.inputs)
                self.truth = plant.truth()
            tr = self.truth
            publish(encode(stamp, tr.position, tr.velocity, tr.effort))
            if sched.index % self._temp_every == 0:
                temp = tr.temperature
                for k, pub in self._temp_pubs:
                    pub.publish(encode_temperature(stamp, temp[k]))
            if self._plates:
                self._plates.publish(stamp, sched.index, self.bench_started)
            if not self.estopped:
                reason = plant_interlock(params, tr)
                if reason is not None:
                    self.trip(reason)


def create_node(**node_kwargs: Any) -> ClutchPlant:
    """The ``clutch_plant`` node (see :mod:`clutch_twin.nodes.table`)."""
    return ClutchPlant(**node_kwargs)


def main(args: Sequence[str] | None = None) -> int:
    return run_node(create_node, args)


if __name__ == "__main__":
    raise SystemExit(main())
