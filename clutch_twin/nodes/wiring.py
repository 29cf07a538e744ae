"""How the bench device nodes are wired together over DDS (the wiring table).

The device nodes wrap the SAME models as the in-process bench
(:class:`clutch_twin.bench.devices.BenchDevices`), one node per device; a
node only translates messages into its model's ``step`` and back.  All names
are relative (the nodes run in the namespace ``/bench``).  Besides the
public topics of DESIGN §3, the devices talk over four internal topics
(``internal/*``), which a controller never needs.

Per node (``in`` = subscribed, ``out`` = published):

* ``solenoid_valve`` -- one ``ClutchHydraulics`` per pack.
  in: ``valve/<k>/command`` (std_msgs/Float64, 0..1), ``estop``; for the
  start and the watchdog also ``motor/*``, ``brake/current_command``,
  ``controller/status`` (so do the other stepping devices, for the start).
  out: ``truth/pressure/<k>`` (sensor_msgs/FluidPressure [Pa], every period);
  ``internal/clamp_force`` (sensor_msgs/JointState, names = packs, position =
  piston travel [m], effort = clamp force on the plates [N], every tick).
* ``clutch_actuator`` -- one ``ClutchActuator`` (travel lag, diaphragm + cushion
  clamp-load curve) per dry clutch (the packs with a ``<k>.*`` section).
  in: ``actuator/<k>/command`` (std_msgs/Float64, 0 released .. 1 engaged),
  ``estop``; watchdog topics as above.
  out: ``internal/clamp_force`` (as the valve: names = the dry clutches,
  position = bearing travel [m], effort = clamp load [N], every tick);
  ``internal/actuator_info`` (DiagnosticStatus, once, latched: values
  ``packs`` and ``initial_command.<k>``, which the controller starts its
  program from).
* ``drive_motor`` -- ``DriveMotor``.
  in: ``motor/speed_command`` [rad/s], ``motor/torque_limit`` [N·m],
  ``estop``, ``truth/joint_states`` (velocity of joint ``motor``: the drive's
  own speed feedback; the joint ``at.motor_torque`` of ``internal/bench_info`` when
  the plant names one, e.g. the dry rig's ``flywheel``); watchdog topics as above.
  out: ``internal/motor_torque`` (JointState, joint ``motor``, effort = torque
  on the rotor [N·m], every tick, and at once on estop).
* ``powder_brake`` -- ``PowderBrake``.
  in: ``brake/current_command`` [A], ``estop``, ``truth/joint_states``
  (velocity of joint ``brake``, for the slip power).
  out: ``internal/brake_torque`` (JointState, joint ``brake``, effort =
  torque magnitude [N·m]; position and velocity empty, every tick).
* ``load_motor`` (centrifugal dyno) -- ``LoadMotor``.
  in: ``load_motor/torque_command`` [N·m], ``estop``, ``truth/joint_states``
  (velocity of the joint ``internal/bench_info`` names as ``at.load_torque``).
  out: ``internal/load_torque`` (JointState, joint ``load``, effort = signed torque
  on the load inertia [N·m], every tick).
* ``accelerometer`` (centrifugal dyno) -- one ``Accelerometer`` per sensor.
  in: ``truth/joint_states`` (every sample). out: ``sensors/acceleration/<name>``
  (sensor_msgs/Imu, one per sample at ``sample_rate``, in bursts of one batch).
* ``clutch_plant`` -- ``Drivetrain`` (driveline, packs, plate thermal).
  in: the ``internal/*`` inputs above that the network binds (latest value held), ``estop``.
  out: ``truth/joint_states`` (every period), ``truth/temperature/<k>``
  (sensor_msgs/Temperature [°C], 100 Hz; packs with plate thermal only, not a
  dry disc), ``internal/bench_info`` (once, latched); for a pack with a plate
  stack ``truth/plates/<k>`` (JointState, every period) and
  ``truth/temperature_field/<k>`` (Image 32FC1, 10 Hz),
  :mod:`clutch_twin.nodes.plate_truth`.
* ``torque_speed_sensor``: in ``truth/joint_states``; out
  ``sensors/torque_speed/input`` and ``.../output`` at its ``rate``.
* ``pressure_sensor``: in ``truth/pressure/<k>``; out ``sensors/pressure/<k>``
  at its ``rate``.
* ``temperature_sensor``: in ``truth/temperature/<k>``; out
  ``sensors/temperature/<k>`` at its ``rate`` (timer).
* ``clamp_load_sensor``: in ``internal/actuator_info`` (its channels) and
  ``internal/clamp_force`` (the dry clutches' loads); out
  ``sensors/clamp_load/<k>`` (geometry_msgs/WrenchStamped, force.z [N]) at its
  ``rate``.
* ``controller``: in ``sensors/*``, ``internal/bench_info``, ``estop``,
  ``controller/status``; out the command topics and ``controller/status``.
* ``estop`` and ``controller/status`` are also published by the device
  nodes that trip (interlocks, watchdog; see Safety).

``internal/bench_info`` (diagnostic_msgs/DiagnosticStatus): ``name`` =
``bench_info``, ``hardware_id`` = ``clutch_plant``, values ``packs`` (comma
separated), ``ratio.<k>`` (input/output speed ratio of pack ``k``) and
``device_period`` [s], and ``at.<channel>`` (the inertia each device torque acts on, e.g.
``at.motor_torque``: the drive motor (the dry rig's ``flywheel``, the dyno's ``drive``) and
the load motor follow that joint's speed); the controller learns the pack ratios from it.

QoS (values in :data:`clutch_twin.nodes.names.QOS`): every publisher of a
periodic topic (truth, sensors, internal) uses ``bench`` (reliable, keep-last
10, volatile); subscriptions are reliable and volatile too, keep-last 1 where
the node holds only the latest value (``latest``: plant inputs, speed
feedback, controller measurements) and keep-last 200 where every sample is
integrated (``samples``: the sensor nodes); commands and the public ``estop``
use ``command``; ``controller/status`` is published transient-local
(``status``) and subscribed reliable/volatile by the nodes (``status_sub``,
compatible with any publisher); ``internal/bench_info`` and
``internal/estop`` are reliable, transient-local, depth 1.  Periodic topics
are published and read as serialized CDR (the encoders of
:mod:`clutch_twin.bag.messages`, byte-identical to what the in-process runner
writes), which costs a fraction of rclpy's message conversion.

Internal topics besides the device wiring above:

* ``internal/estop`` (std_msgs/Bool, transient-local, depth 1): the stop
  state, published only by the e-stop latch in ``clutch_plant``, which alone
  subscribes the public ``estop`` (see :mod:`clutch_twin.nodes.safety`);
  every other node takes the stop from here, so a one-shot volatile
  ``ros2 topic pub --once estop ...`` reaches every device, and a device that
  (re)joins late still sees an active stop.
* ``internal/heartbeat`` (std_msgs/Header, frame_id = node name, stamp = its
  clock): published by the controller at ``command_rate`` from a timer of its
  own; feeds the watchdog.
* ``internal/lockstep/<node>`` (diagnostic_msgs/DiagnosticStatus, reliable,
  volatile, depth 1000), lockstep only: the handshake of participant
  ``<node>`` and of ``bench_clock`` (``done <t ns>`` with its message counts
  per topic, ``ready <round>``, ``join <round>``; :mod:`clutch_twin.nodes.lockstep`).
* ``/diagnostics`` (diagnostic_msgs/DiagnosticArray): every node's health at
  1 Hz and on change (:mod:`clutch_twin.nodes.diagnostics`); device nodes
  report their overruns there, and the recorder records it.

Start: the stepping devices (valve, drive, brake, plant) hold their models at
their initial state -- ``t = 0`` of ``clutch-twin run`` -- until the bench
starts: at the first accepted command on any command topic or a
``controller/status`` in state running (:meth:`BenchNode.start_bench`).
Until then the truth topics carry the initial state with advancing stamps
(the sensors and a controller see the bench) and the interlocks watch it; a
program therefore meets the same initial state over DDS as in-process, however
long the bench waited for its controller.

Timing: every node runs on its own ROS clock (``use_sim_time`` honoured).
A device node keeps a :class:`~clutch_twin.nodes.schedule.PeriodSchedule`: on
each timer tick it runs every whole device period that has become due on its
clock since it started (catch-up: as many periods in one tick as elapsed, up
to ``MAX_CATCH_UP`` = 20), and never a stamp without its period integrated:
physics never freezes while the stamps run on, no period is skipped.  A node
more than 20 periods behind runs the rest on the next ticks (its model time
and stamps lag its clock meanwhile: its clock is slowed; integrating a second
of held inputs at once would race the shafts).  Every late tick is an
overrun: counted per node (late ticks, periods caught up, worst lag, ticks
that left a backlog), reported on
``/diagnostics`` (hence in the bag) and summed up by the launcher at the end.
The periods caught up in one tick use the inputs held at that tick: a bag
with overruns is less faithful, and says so.  Lockstep
(:mod:`clutch_twin.nodes.lockstep`) has no overruns: the clock waits.  Each period's truth
sample is stamped with the model time ``start + index * device_period``.  The
plant steps with the latest value it holds of each internal input: one period
of latency between device nodes, where the in-process bench has none.  The
sensor nodes take ``dt`` from the stamps of the truth messages and publish,
with the truth stamp, when the stamp enters a new period of their rate.
Sensor noise is seeded as in the in-process bench with run seed 0.

Safety:

* ``estop`` true (relayed by the latch on ``internal/estop``): the valves drain at once (``ClutchHydraulics.drain_now``);
  the drive goes to ``DriveMotor.estop()`` (electric: no torque; diesel: fuel
  cut, only its friction drag remains) and publishes that torque at once; the
  plant zeroes the drive torque it holds and, while the estop lasts, applies
  no positive drive torque.  The powder brake keeps its current (it holds the
  load, as in the in-process bench and the controller's safe state).
  Interlocks are not evaluated during an estop.  ``estop`` false: every
  device follows the latest command it received again.
* Interlocks (the checks and texts of ``BenchDevices.interlock``):
  ``clutch_plant`` trips on plate over-temperature and over-speed,
  ``powder_brake`` on slip power above its rating for longer than
  ``overpower_trip_time``.  A trip puts the node in its safe state, publishes
  a ``controller/status`` (:func:`device_status`: ``hardware_id`` = the node
  name, level ERROR, message ``aborted``, values ``state`` = aborted and
  ``reason``) and then ``estop`` true.
* Watchdog (``solenoid_valve`` and ``drive_motor``,
  :class:`~clutch_twin.nodes.safety.Watchdog`): armed by an accepted command
  on ``valve/*``, ``motor/*`` or ``brake/*`` or by a ``controller/status`` in
  state running; fed by accepted commands and ``internal/heartbeat``.  Once
  armed, a silence over ``watchdog_timeout`` trips it like an interlock,
  reason ``watchdog: no command for X s``, when the controller is dead (no
  heartbeat or command publisher left in the graph) or silent for more than
  10 timeouts; a shorter silence of a controller still in the graph is a
  starved controller: counted, reported, no trip.  A status done or aborted
  disarms it; it stays disarmed until a status running or an estop release.
* Rejected messages -- non-finite values or values outside what a valid
  shift program may send (:func:`command_range`), undecodable buffers, truth
  stamps not after the previous one -- are counted in
  ``rejector.rejected[topic]`` with a throttled warning; they neither act nor
  feed the watchdog.

The helpers live by concern in :mod:`~clutch_twin.nodes.names` (names, QoS;
no ROS), :mod:`~clutch_twin.nodes.schedule`, :mod:`~clutch_twin.nodes.cdr`,
:mod:`~clutch_twin.nodes.status`, :mod:`~clutch_twin.nodes.safety`,
:mod:`~clutch_twin.nodes.diagnostics` and :mod:`~clutch_twin.nodes.base`;
this module re-exports them for the node modules.
"""
from __future__ import annotations

from clutch_twin.nodes.base import LATEST_QOS, STATUS_SUB_QOS, BenchNode
from clutch_twin.nodes.cdr import JointField, JointStateDecoder, joint_columns
from clutch_twin.nodes.common import qos
from clutch_twin.nodes.names import (
    BENCH_INFO, BRAKE_COMMAND, BRAKE_TORQUE, CLAMP_FORCE, DIAGNOSTICS, ESTOP, ESTOP_LATCHED,
    HEARTBEAT, LOAD_SHAFT, LOAD_TORQUE, LOAD_TORQUE_COMMAND, MOTOR_TORQUE, SHAFT_JOINTS, SHAFT_TOPICS, SPEED_COMMAND, STATUS, TORQUE_LIMIT,
    TACHOMETERS, TRUTH_JOINTS, command_range, command_topics, sensor_acceleration,
    sensor_pressure, sensor_temperature,
    truth_pressure, truth_temperature, valve_command)
from clutch_twin.nodes.safety import EstopLatch, Watchdog
from clutch_twin.nodes.schedule import Overruns, PeriodSchedule, StampClock
from clutch_twin.nodes.status import (
    BenchInfo, bench_info_status, device_status, parse_bench_info, program_status, status_fields)

__all__ = [
    "BENCH_INFO", "BRAKE_COMMAND", "BRAKE_TORQUE", "CLAMP_FORCE", "DIAGNOSTICS", "ESTOP",
    "ESTOP_LATCHED", "HEARTBEAT", "INFO_QOS", "LOAD_SHAFT", "LOAD_TORQUE", "LOAD_TORQUE_COMMAND",
    "TACHOMETERS", "sensor_acceleration", "LATEST_QOS", "MOTOR_TORQUE", "SAMPLES_QOS",
    "SHAFT_JOINTS", "SHAFT_TOPICS", "SPEED_COMMAND", "STATUS", "STATUS_SUB_QOS", "TORQUE_LIMIT",
    "TRUTH_JOINTS", "BenchInfo", "BenchNode", "EstopLatch", "JointField", "JointStateDecoder", "joint_columns",
    "Overruns", "PeriodSchedule", "StampClock", "Watchdog", "bench_info_status",
    "command_range", "command_topics", "device_status", "parse_bench_info", "program_status",
    "sensor_pressure", "sensor_temperature", "status_fields", "truth_pressure",
    "truth_temperature", "valve_command",
]

#: ``internal/bench_info``: latched, so a controller started later still gets it.
INFO_QOS = qos("info")

#: Subscriptions of the sensor nodes, which integrate every truth sample: a deep
#: queue rides out a burst (a late publisher catching up) without losing one.
SAMPLES_QOS = qos("samples")
