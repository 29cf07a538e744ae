"""Drive motor / diesel engine and magnetic powder brake (clutch_twin.physics.motor, .brake)."""
from __future__ import annotations

import math

import pytest

from clutch_twin.physics.brake import PowderBrake, PowderBrakeParams
from clutch_twin.physics.motor import DriveMotor, DriveMotorParams
from clutch_twin.physics.params import ParamError, check_bounds

DT = 1e-3
RPM = math.pi / 30.0


class Shaft:
    """A rigid inertia driven by the motor against a load torque (explicit, tiny dt)."""

    def __init__(self, motor: DriveMotor, inertia: float = 0.5, speed: float = 0.0) -> None:
        self.motor = motor
        self.inertia = inertia
        self.speed = speed

    def run(self, duration: float, command: float | None, load: float = 0.0,
            torque_limit: float | None = None) -> list[tuple[float, float]]:
        """``(speed, motor torque)`` per step; ``load`` opposes the motor (constant sign)."""
        out = []
        for _ in range(int(round(duration / DT))):
            t = self.motor.step(DT, self.speed, command, torque_limit)
            self.speed += (t - load) / self.inertia * DT
            out.append((self.speed, t))
        return out


# ------------------------------------------------------------------ electric drive

def test_electric_drive_settles_at_its_set_point_with_moderate_overshoot() -> None:
    shaft = Shaft(DriveMotor(DriveMotorParams()))
    trace = shaft.run(3.0, 100.0)
    assert shaft.speed == pytest.approx(100.0, abs=0.01)
    assert 100.0 < max(w for w, _ in trace) < 115.0
    assert all(math.isfinite(w) for w, _ in trace)


def test_electric_drive_holds_speed_against_a_load_step() -> None:
    motor = DriveMotor(DriveMotorParams())
    shaft = Shaft(motor, speed=0.0)
    shaft.run(3.0, 100.0)
    trace = shaft.run(4.0, 100.0, load=300.0)     # 30 kW, within the rating
    dip = min(w for w, _ in trace)
    assert 85.0 < dip < 100.0                     # a transient dip, no stall
    assert shaft.speed == pytest.approx(100.0, abs=0.01)   # integral action: no steady error
    assert motor.torque == pytest.approx(300.0, rel=1e-3)
    assert motor.limit == "none"
    assert motor.power == pytest.approx(motor.torque * shaft.speed)


def test_torque_is_clipped_to_max_torque_at_low_speed() -> None:
    motor = DriveMotor(DriveMotorParams(max_torque=2000.0))
    shaft = Shaft(motor, inertia=100.0)
    trace = shaft.run(0.3, 500.0)
    assert max(t for _, t in trace) == pytest.approx(2000.0)
    assert motor.limit == "torque"
    # accelerating at the limit: dw/dt = T_max / J once the lag has settled
    (w1, _), (w2, _) = trace[100], trace[250]
    assert (w2 - w1) / (150 * DT) == pytest.approx(2000.0 / 100.0, rel=1e-6)


def test_power_limit_caps_torque_at_high_speed() -> None:
    p = DriveMotorParams()
    motor = DriveMotor(p)
    shaft = Shaft(motor, inertia=2.0, speed=300.0)
    shaft.run(0.3, 500.0)
    assert motor.limit == "power"
    assert motor.torque == pytest.approx(p.rated_power / shaft.speed, rel=0.01)
    assert motor.power <= p.rated_power * (1.0 + 1e-9)
    # regeneration is power-limited too
    shaft.speed = 400.0
    shaft.run(0.05, 0.0)
    assert motor.torque < 0.0
    assert abs(motor.power) <= p.rated_power * (1.0 + 1e-9)
    assert motor.limit == "power"


def test_external_torque_limit_is_honoured_and_reported() -> None:
    motor = DriveMotor(DriveMotorParams())
    shaft = Shaft(motor, inertia=1.0)
    trace = shaft.run(0.5, 300.0, torque_limit=250.0)
    assert max(abs(t) for _, t in trace) <= 250.0
    assert motor.limit == "external"


def test_speed_command_is_clipped_to_max_speed() -> None:
    p = DriveMotorParams(rated_power=1e7)
    motor = DriveMotor(p)
    shaft = Shaft(motor, inertia=0.5, speed=p.max_speed - 5.0)
    shaft.run(2.0, 1.0e4)
    assert motor.speed_setpoint == p.max_speed
    assert shaft.speed == pytest.approx(p.max_speed, abs=0.05)
    assert motor.limit == "speed"


def test_anti_windup_recovery_does_not_depend_on_how_long_the_drive_saturated() -> None:
    overshoots = []
    for duration in (0.1, 1.0):
        motor = DriveMotor(DriveMotorParams(rated_power=1.0e9))
        shaft = Shaft(motor, inertia=0.5)
        shaft.run(duration, 0.0, load=2500.0)    # a load beyond max_torque: saturated
        assert motor.limit == "torque"
        assert shaft.speed < -150.0
        trace = shaft.run(3.0, 0.0, load=0.0)
        overshoots.append(max(w for w, _ in trace))
        assert abs(shaft.speed) < 1e-3
    # a wound-up integrator would overshoot ten times as far after 1 s as after 0.1 s
    assert overshoots[1] == pytest.approx(overshoots[0], rel=1e-6)
    assert overshoots[0] < 40.0


def test_estop_removes_torque_until_reset() -> None:
    motor = DriveMotor(DriveMotorParams())
    shaft = Shaft(motor, speed=100.0)
    shaft.run(0.5, 100.0, load=200.0)
    motor.estop()
    trace = shaft.run(0.5, 100.0, load=200.0)
    assert all(t == 0.0 for _, t in trace)
    motor.reset()
    shaft.run(3.0, 100.0, load=200.0)
    assert shaft.speed == pytest.approx(100.0, abs=0.05)


# ------------------------------------------------------------------ diesel engine

def diesel(**kw: float) -> DriveMotor:
    return DriveMotor(DriveMotorParams(motor_type="diesel", **kw))


def test_diesel_runs_at_the_governed_speed_without_load() -> None:
    motor = diesel()
    shaft = Shaft(motor, inertia=1.0, speed=100.0)
    shaft.run(5.0, None)
    assert shaft.speed == pytest.approx(2200.0 * RPM, rel=1e-4)


@pytest.mark.parametrize("load_fraction", [0.25, 0.5, 1.0])
def test_diesel_speed_droops_in_proportion_to_load(load_fraction: float) -> None:
    p = DriveMotorParams(motor_type="diesel")
    motor = DriveMotor(p)
    shaft = Shaft(motor, inertia=1.0, speed=p.governed_speed)
    shaft.run(5.0, None, load=load_fraction * p.diesel_max_torque)
    expected = p.governed_speed * (1.0 - p.governor_droop * load_fraction)
    assert shaft.speed == pytest.approx(expected, rel=1e-4)
    assert motor.torque == pytest.approx(load_fraction * p.diesel_max_torque, rel=1e-4)


def test_diesel_overload_pulls_the_engine_down_at_full_load_torque() -> None:
    p = DriveMotorParams(motor_type="diesel")
    motor = DriveMotor(p)
    shaft = Shaft(motor, inertia=1.0, speed=p.governed_speed)
    trace = shaft.run(1.0, None, load=1.5 * p.diesel_max_torque)
    assert max(t for _, t in trace) == pytest.approx(p.diesel_max_torque)
    assert motor.limit == "torque"
    assert shaft.speed < p.governed_speed * (1.0 - p.governor_droop)


def test_diesel_gives_no_negative_torque_beyond_its_friction() -> None:
    p = DriveMotorParams(motor_type="diesel", diesel_friction_torque=40.0)
    motor = DriveMotor(p)
    shaft = Shaft(motor, inertia=1.0, speed=p.governed_speed)
    trace = shaft.run(1.0, None, load=-500.0)     # the load drives the engine over speed
    assert min(t for _, t in trace) == pytest.approx(-40.0)
    assert all(t >= -40.0 for _, t in trace)


def test_diesel_set_point_is_clipped_to_idle_and_governed_speed() -> None:
    p = DriveMotorParams(motor_type="diesel")
    motor = diesel()
    motor.step(DT, 150.0, 10.0)
    assert motor.speed_setpoint == p.idle_speed
    motor.step(DT, 229.0, 1000.0)
    assert motor.speed_setpoint == p.governed_speed
    assert motor.limit == "speed"


def test_diesel_estop_cuts_fuel_leaving_friction_drag() -> None:
    p = DriveMotorParams(motor_type="diesel")
    motor = DriveMotor(p)
    shaft = Shaft(motor, inertia=1.0, speed=p.governed_speed)
    shaft.run(0.5, None, load=200.0)
    motor.estop()
    assert motor.step(DT, 200.0, None) == -p.diesel_friction_torque
    assert motor.step(DT, 0.0, None) == 0.0       # no drag at standstill


def test_motor_parameters_are_validated() -> None:
    with pytest.raises(ParamError, match="idle_speed.*above governed_speed"):
        check_bounds(DriveMotorParams(idle_speed=300.0))
    with pytest.raises(ParamError, match="motor_type: must be one of electric, diesel"):
        DriveMotor(DriveMotorParams(motor_type="steam"))
    with pytest.raises(ValueError, match="dt must be > 0"):
        DriveMotor(DriveMotorParams()).step(0.0, 0.0, 0.0)


# ------------------------------------------------------------------ powder brake

def brake_run(brake: PowderBrake, duration: float, current: float, speed: float = 0.0) -> list[float]:
    return [brake.step(DT, current, speed) for _ in range(int(round(duration / DT)))]


def test_brake_torque_follows_current_with_the_coil_lag() -> None:
    p = PowderBrakeParams()
    brake = PowderBrake(p)
    trace = brake_run(brake, 1.0, 1.0)
    final = brake.target_torque
    assert final == pytest.approx(p.torque_per_amp * (1.0 - p.current_offset)
                                  - 0.5 * p.hysteresis * p.rated_torque)
    t0 = p.residual_torque * p.rated_torque
    at_tau = trace[int(round(p.time_constant / DT)) - 1]
    assert (at_tau - t0) / (final - t0) == pytest.approx(1.0 - math.exp(-1.0), rel=1e-6)
    assert trace[-1] == pytest.approx(final, rel=1e-4)
    assert all(b >= a for a, b in zip(trace, trace[1:]))


@pytest.mark.parametrize("current, expected", [(0.0, 50.0), (0.05, 50.0), (1.0, 1620.0 - 75.0),
                                               (2.0, 3420.0 - 75.0), (10.0, 5000.0)])
def test_brake_static_characteristic_with_residual_and_saturation(current: float, expected: float) -> None:
    brake = PowderBrake(PowderBrakeParams())
    brake_run(brake, 1.5, current)
    assert brake.torque == pytest.approx(expected, rel=1e-5)
    assert brake.saturated is (current >= 10.0)


def test_brake_hysteresis_gives_more_torque_on_the_falling_branch() -> None:
    p = PowderBrakeParams()
    rising = PowderBrake(p)
    brake_run(rising, 1.5, 1.5)
    falling = PowderBrake(p)
    brake_run(falling, 1.5, 2.5)
    brake_run(falling, 1.5, 1.5)
    assert falling.torque - rising.torque == pytest.approx(p.hysteresis * p.rated_torque, rel=1e-4)
    assert falling.static_torque(1.5) == rising.static_torque(1.5)


@pytest.mark.parametrize("torque", [300.0, 1352.0, 4000.0])
def test_current_for_a_load_torque_inverts_the_rising_branch(torque: float) -> None:
    brake = PowderBrake(PowderBrakeParams())
    current = brake.current_for(torque)
    brake_run(brake, 2.0, current)
    assert brake.torque == pytest.approx(torque, rel=1e-6)


def test_current_for_rejects_torques_beyond_the_rating() -> None:
    brake = PowderBrake(PowderBrakeParams())
    assert brake.current_for(10.0) == 0.0
    with pytest.raises(ValueError, match="beyond the brake's reach"):
        brake.current_for(6000.0)


def test_brake_torque_is_independent_of_slip_speed() -> None:
    a, b = PowderBrake(PowderBrakeParams()), PowderBrake(PowderBrakeParams())
    assert brake_run(a, 0.5, 1.2, speed=0.0) == brake_run(b, 0.5, 1.2, speed=-150.0)


def test_slip_power_above_the_rating_is_reported() -> None:
    p = PowderBrakeParams()
    brake = PowderBrake(p)
    brake_run(brake, 1.0, 2.0, speed=5.0)
    assert not brake.slip_power_exceeded and brake.overpower_time == 0.0
    assert brake.slip_power == pytest.approx(brake.torque * 5.0)
    brake_run(brake, 0.25, 2.0, speed=-20.0)           # ~3250 N*m * 20 rad/s = 65 kW
    assert brake.slip_power_exceeded
    assert brake.overpower_time == pytest.approx(0.25, abs=1.5 * DT)
    assert brake.max_slip_power_seen == pytest.approx(brake.torque * 20.0)
    brake_run(brake, 0.1, 2.0, speed=1.0)
    assert not brake.slip_power_exceeded
    brake_run(brake, 0.1, 2.0, speed=20.0)
    assert brake.overpower_events == 2
    assert brake.overpower_time == pytest.approx(0.35, abs=2.5 * DT)


def test_brake_estop_de_energises_to_the_remanent_torque() -> None:
    p = PowderBrakeParams()
    brake = PowderBrake(p)
    brake_run(brake, 1.0, 2.0)
    held = brake.torque
    brake.estop()
    trace = brake_run(brake, 2.0, 2.0)
    assert trace[0] > 0.9 * held                         # coil lag: not a step
    assert trace[-1] == pytest.approx(p.residual_torque * p.rated_torque, rel=1e-3)
    assert brake.current == 0.0
    brake.reset()
    brake_run(brake, 1.0, 2.0)
    assert brake.torque > 0.9 * held


def test_brake_parameters_are_validated() -> None:
    with pytest.raises(ParamError, match="rated_current.*no torque above the residual"):
        PowderBrake(PowderBrakeParams(rated_current=0.1))
    with pytest.raises(ParamError, match="residual_torque: must be <= 1"):
        check_bounds(PowderBrakeParams(residual_torque=1.5))
