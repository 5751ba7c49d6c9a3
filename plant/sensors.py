"""Sensor models: accelerometer, gyroscope, magnetometer, barometer, GPS and motion capture,
each at its own rate with its own seeded random generator (DESIGN.md, "The plant").

What each one measures, before its errors:

* accelerometer: specific force R^T (a + g e_z) in body FLU; gyroscope: body rates;
* magnetometer: the home field (:mod:`sitl_common.earth`) in the body frame;
* barometer: International Standard Atmosphere pressure and temperature at the altitude;
* GPS: the geodetic fix and NWU velocity, delivered ``latency_s`` after it was measured
  (``time_usec`` of a HIL_GPS is when it is sent, as PX4's Gazebo GPS plugin does; the autopilot
  knows the latency as a parameter, like PX4's EKF2_GPS_DELAY);
* motion capture: position and attitude, delivered after its own latency.

Errors follow PX4's Gazebo plugins (rotors_simulator / PX4-SITL_gazebo): three-axis sensors add
white noise of a noise density (sigma = density * sqrt(rate), the Kalibr IMU noise model of
Nikolic et al. that the plugins cite), a constant bias (given, or drawn once per flight with a
turn-on sigma) and a bias random walk; the barometer adds white noise in pascal and a linear
drift (gazebo_barometer_plugin); the GPS adds white noise and a first-order Gauss-Markov error
that starts at zero (gazebo_gps_plugin: 60 s correlation time). A sensor whose errors are all
zero is exact: the ``ideal`` profile sends the very values the project always sent.

Profiles are TOML files (``missions/sensors/``: ``ideal``, ``typical``, ``mocap``), read by
:mod:`sitl_common.sensor_profile`.
"""

from __future__ import annotations

import math
import random
from collections import deque

from plant.rigid_body import RigidBodyState, State
from sitl_common.config import ConfigError
from sitl_common.earth import EARTH_FIELD_NWU
from sitl_common.frames import Home
from sitl_common.jit import kernel
from sitl_common.quaternions import Quaternion, Vector3, rotate_inverse_kernel
from sitl_common.samples import (
    SENSOR_ACCEL,
    SENSOR_ALL,
    SENSOR_BARO,
    SENSOR_GYRO,
    SENSOR_MAG,
    GpsSample,
    ImuSample,
    PoseSample,
)
from sitl_common.sensor_profile import GpsSpec, MocapSpec, SensorProfile, TriadSpec

ZERO: Vector3 = (0.0, 0.0, 0.0)


def isa_pressure_hpa(altitude_amsl: float) -> float:
    """International Standard Atmosphere pressure [hPa] below 11 km."""
    pressure: float = 1013.25 * (1.0 - 2.25577e-5 * altitude_amsl) ** 5.25588
    return pressure


def isa_altitude(pressure_hpa: float) -> float:
    """The ISA altitude [m AMSL] of a pressure [hPa] (the inverse of :func:`isa_pressure_hpa`)."""
    altitude: float = (1.0 - (pressure_hpa / 1013.25) ** (1.0 / 5.25588)) / 2.25577e-5
    return altitude


def isa_temperature_c(altitude_amsl: float) -> float:
    return 15.0 - 0.0065 * altitude_amsl


@kernel
def imu_truth(s: State, acceleration: Vector3, gravity: float) -> tuple[Vector3, Vector3]:
    """What the accelerometer and the magnetometer measure before their errors, in the state
    ``s`` under the world ``acceleration``: the specific force R^T (a + g e_z) and the home
    field R^T B, body FLU. The plant's physics step returns them with the state it integrates
    (:func:`plant.model.flight_step`), so sensing costs no rotation in Python."""
    q = (s[6], s[7], s[8], s[9])
    return (rotate_inverse_kernel(q, (acceleration[0], acceleration[1],
                                      acceleration[2] + gravity)),
            rotate_inverse_kernel(q, EARTH_FIELD_NWU))


# --------------------------------------------------------------------------- models


def _every(rate_hz: float, physics_rate_hz: float, where: str) -> int:
    """Physics steps between two samples of a sensor at ``rate_hz`` (0: every step)."""
    if rate_hz == 0.0:
        return 1
    if rate_hz > physics_rate_hz:
        raise ConfigError(f"{where}: rate {rate_hz:g} Hz is above the physics rate "
                          f"{physics_rate_hz:g} Hz")
    return max(1, int(round(physics_rate_hz / rate_hz)))


def _next_due(k: int, every: int) -> int:
    """The step after k at which a sensor sampled every ``every`` steps is due again. A sample
    is taken at the first sensed step at or after its due step, so a sensor keeps its rate
    whatever the sensor rate (250 Hz sensing, a 20 Hz GPS: a fix every 50 ms, not at the
    steps that are multiples of both, 100 ms)."""
    return (k // every + 1) * every


class Triad:
    """A three-axis sensor: truth + bias (constant, turn-on, random walk) + white noise."""

    def __init__(self, spec: TriadSpec, rate_hz: float, rng: random.Random) -> None:
        self.exact = spec.exact
        self.rng = rng
        self.sigma = spec.noise_density * math.sqrt(rate_hz)
        self.walk = spec.bias_random_walk / math.sqrt(rate_hz)
        on = spec.turn_on_bias_sigma
        self.bias = [b + (rng.gauss(0.0, on) if on else 0.0) for b in spec.bias]

    def measure(self, v: Vector3) -> Vector3:
        if self.exact:
            return v
        g, b, sigma, walk = self.rng.gauss, self.bias, self.sigma, self.walk
        if walk:
            b[0] += walk * g(0.0, 1.0)
            b[1] += walk * g(0.0, 1.0)
            b[2] += walk * g(0.0, 1.0)
        return (v[0] + b[0] + sigma * g(0.0, 1.0), v[1] + b[1] + sigma * g(0.0, 1.0),
                v[2] + b[2] + sigma * g(0.0, 1.0))


def _rng(seed: int, name: str) -> random.Random:
    """One generator per sensor, so adding draws to one never shifts another's sequence."""
    return random.Random(f"{seed}/{name}")


class Imu:
    """What HIL_SENSOR carries: accelerometer, gyroscope, magnetometer and barometer, each
    sampled at its own rate; a sensor with nothing new at a step keeps its last value and its
    ``fields_updated`` bits are cleared (as PX4's simulators send it)."""

    def __init__(self, profile: SensorProfile, home: Home, gravity: float,
                 physics_rate_hz: float, seed: int) -> None:
        self.home, self.gravity = home, gravity
        rate = physics_rate_hz
        p = profile
        self.every = (
            _every(p.accelerometer.rate_hz, rate, "[accelerometer]"),
            _every(p.gyroscope.rate_hz, rate, "[gyroscope]"),
            _every(p.magnetometer.rate_hz, rate, "[magnetometer]"),
            _every(p.barometer.rate_hz, rate, "[barometer]"),
        )
        self.accel, self.gyro, self.mag = (
            Triad(spec, rate / every, _rng(seed, name)) for spec, every, name in
            zip((p.accelerometer, p.gyroscope, p.magnetometer), self.every,
                ("accelerometer", "gyroscope", "magnetometer"), strict=False))
        self.baro = p.barometer
        self.baro_sigma = p.barometer.noise_pa
        self.baro_rng = _rng(seed, "barometer")
        self._last = (ZERO, ZERO, ZERO, (0.0, 0.0, 0.0))
        self._due = [0, 0, 0, 0]  # the steps at which each sensor is due (:func:`_next_due`)
        # every sensor exact and sampled every step (the ideal profile): nothing but the truth
        self._exact = (self.every == (1, 1, 1, 1) and self.accel.exact and self.gyro.exact
                       and self.mag.exact and self.baro.exact)

    @property
    def exact(self) -> bool:
        """Every sensor exact and sampled every step (the ideal profile): a sample is the truth
        of its step alone, whatever steps were sampled before (no state between samples)."""
        return self._exact

    def measure(self, k: int, time_usec: int, s: RigidBodyState,
                acceleration: Vector3) -> ImuSample:
        """The sample at step k in the state ``s`` under the world ``acceleration``."""
        specific_force, field = imu_truth(s.as_tuple(), acceleration, self.gravity)
        return self.sample(k, time_usec, specific_force, s.angular_rate, field, s.position[2])

    def sample(self, k: int, time_usec: int, specific_force: Vector3, angular_rate: Vector3,
               field: Vector3, z: float) -> ImuSample:
        """The sample at step k from the truth (:func:`imu_truth`, the body rates and the
        height z above home) with each sensor's errors, for the sensors due at k."""
        if self._exact:
            altitude = self.home.alt_m + z
            return tuple.__new__(ImuSample, (  # a named tuple's own __new__ costs as much again
                time_usec, specific_force, angular_rate, field, isa_pressure_hpa(altitude),
                altitude, isa_temperature_c(altitude), SENSOR_ALL))
        f, w, m, b = self._last
        ea, eg, em, eb = self.every
        due = self._due  # each sensor's next due step, :func:`_next_due` inlined (per step)
        bits = 0
        if k >= due[0]:
            due[0] = (k // ea + 1) * ea
            f = self.accel.measure(specific_force)
            bits |= SENSOR_ACCEL
        if k >= due[1]:
            due[1] = (k // eg + 1) * eg
            w = self.gyro.measure(angular_rate)
            bits |= SENSOR_GYRO
        if k >= due[2]:
            due[2] = (k // em + 1) * em
            m = self.mag.measure(field)
            bits |= SENSOR_MAG
        if k >= due[3]:
            due[3] = (k // eb + 1) * eb
            b = self._barometer(time_usec * 1e-6, self.home.alt_m + z)
            bits |= SENSOR_BARO
        self._last = (f, w, m, b)
        return ImuSample(time_usec, f, w, m, b[0], b[1], b[2], bits)

    def _barometer(self, t: float, altitude: float) -> Vector3:
        """(pressure hPa, pressure altitude m, temperature deg C) at the true altitude."""
        if self.baro.exact:
            return (isa_pressure_hpa(altitude), altitude, isa_temperature_c(altitude))
        error_pa = self.baro_sigma * self.baro_rng.gauss(0.0, 1.0) + self.baro.drift_pa_per_s * t
        pressure = isa_pressure_hpa(altitude) + error_pa * 0.01
        return (pressure, isa_altitude(pressure), isa_temperature_c(altitude))


class Gps:
    """A GPS receiver: a fix every ``rate_hz`` (none during an outage), errors added in the local
    frame, delivered ``latency_s`` later with the time it is sent."""

    def __init__(self, spec: GpsSpec, home: Home, physics_rate_hz: float, dt_usec: int,
                 seed: int) -> None:
        self.spec, self.home = spec, home
        self.enabled = spec.enabled
        self.every = _every(spec.rate_hz, physics_rate_hz, "[gps]")
        self.latency_usec = int(round(spec.latency_s * 1e6))
        self.rng = _rng(seed, "gps")
        period = self.every * dt_usec * 1e-6
        self.decay = math.exp(-period / spec.error_correlation_s) if spec.error_correlation_s \
            else 0.0
        self.error = [0.0, 0.0, 0.0]  # Gauss-Markov error, starts at zero (gazebo_gps_plugin)
        self.queue: deque[tuple[int, GpsSample]] = deque()
        self._due = 0  # the step at which the next fix is due (:func:`_next_due`)

    def step(self, k: int, time_usec: int, s: RigidBodyState) -> GpsSample | None:
        """The fix that arrives at step k, if any (measured now if one is due)."""
        return self.fix(k, time_usec, s.position, s.velocity)

    def fix(self, k: int, time_usec: int, position: Vector3,
            velocity: Vector3) -> GpsSample | None:
        """:meth:`step` from the true position and velocity."""
        if self.enabled and k >= self._due:
            self._due = _next_due(k, self.every)
            if not self._in_outage(time_usec * 1e-6):
                self.queue.append((time_usec + self.latency_usec,
                                   self._measure(time_usec, position, velocity)))
        queue = self.queue
        if queue and queue[0][0] <= time_usec:
            fix = queue.popleft()[1]
            return fix if fix.time_usec == time_usec else _sent_at(fix, time_usec)
        return None

    def due_steps(self, k: int, end: int) -> list[int]:
        """The steps of [k, end) at which :meth:`fix` measures (a fix due), sensed every step."""
        steps: list[int] = []
        if not self.enabled:
            return steps
        due = max(self._due, k)
        while due < end:
            steps.append(due)
            due = _next_due(due, self.every)
        return steps

    def replay(self, k: int, end: int, dt_usec: int,
               truth: dict[int, tuple[Vector3, Vector3]]) -> GpsSample | None:
        """:meth:`fix` at each step of [k, end) at which it does anything, in order, with the
        true position and velocity of each step a fix is due (``truth``, from
        :meth:`due_steps`): the receiver as if it had been asked at every step of them (a
        compiled segment's, :mod:`sitl.segments`; its random draws too, in the same order).
        The last fix it delivered then (None: none)."""
        last = None
        j = k
        while (j := self.next_event(j, dt_usec)) < end:
            position, velocity = truth.get(j, ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
            fix = self.fix(j, j * dt_usec, position, velocity)
            if fix is not None:
                last = fix
            j += 1
        return last

    def next_event(self, k: int, dt_usec: int) -> int:
        """The first step from k at which :meth:`fix` does anything (a fix due, or one queued
        arriving): until then a step may skip it and nothing changes."""
        due = self._due if self.enabled else 1 << 62
        if self.queue:
            due = min(due, -(-self.queue[0][0] // dt_usec))  # its delivery time, in steps
        return max(due, k)

    def _in_outage(self, t: float) -> bool:
        return any(start <= t < start + duration for start, duration in self.spec.outages)

    def _measure(self, time_usec: int, position: Vector3, velocity: Vector3) -> GpsSample:
        spec = self.spec
        if not spec.exact:
            position, velocity = self._noisy(position), self._noisy_velocity(velocity)
        lat, lon, alt = self.home.to_geodetic(position)
        return GpsSample(time_usec, float(lat), float(lon), float(alt), velocity,
                         spec.satellites, spec.fix_type, spec.eph_m, spec.epv_m)

    def _noisy(self, p: Vector3) -> Vector3:
        g, e, a = self.rng.gauss, self.error, self.decay
        (white_h, white_v), (gm_h, gm_v) = self.spec.position_noise_m, self.spec.error_sigma_m
        scale = math.sqrt(1.0 - a * a)
        for i, sigma in enumerate((gm_h, gm_h, gm_v)):
            e[i] = a * e[i] + sigma * scale * g(0.0, 1.0)
        return (p[0] + e[0] + white_h * g(0.0, 1.0), p[1] + e[1] + white_h * g(0.0, 1.0),
                p[2] + e[2] + white_v * g(0.0, 1.0))

    def _noisy_velocity(self, v: Vector3) -> Vector3:
        g = self.rng.gauss
        h, z = self.spec.velocity_noise_m_s
        return (v[0] + h * g(0.0, 1.0), v[1] + h * g(0.0, 1.0), v[2] + z * g(0.0, 1.0))


def _sent_at(fix: GpsSample, time_usec: int) -> GpsSample:
    return GpsSample(time_usec, fix.lat_deg, fix.lon_deg, fix.alt_m, fix.velocity,
                     fix.satellites, fix.fix_type, fix.eph_m, fix.epv_m)


class Mocap:
    """A motion-capture system: the pose with white noise, delivered ``latency_s`` later."""

    def __init__(self, spec: MocapSpec, physics_rate_hz: float, seed: int) -> None:
        self.spec = spec
        self.every = _every(spec.rate_hz, physics_rate_hz, "[mocap]")
        self.latency_usec = int(round(spec.latency_s * 1e6))
        self.rng = _rng(seed, "mocap")
        self.queue: deque[tuple[int, Vector3, Quaternion]] = deque()
        self._due = 0  # the step at which the next pose is due (:func:`_next_due`)

    def step(self, k: int, time_usec: int, s: RigidBodyState) -> PoseSample | None:
        return self.pose(k, time_usec, s.position, s.attitude)

    def pose(self, k: int, time_usec: int, position: Vector3,
             attitude: Quaternion) -> PoseSample | None:
        """:meth:`step` from the true position and attitude."""
        if k >= self._due:
            self._due = _next_due(k, self.every)
            self.queue.append((time_usec + self.latency_usec, *self._measure(position, attitude)))
        if self.queue and self.queue[0][0] <= time_usec:
            _, position, attitude = self.queue.popleft()
            return PoseSample(time_usec, position, attitude)
        return None

    def _measure(self, p: Vector3, attitude: Quaternion) -> tuple[Vector3, Quaternion]:
        g, sp, sa = self.rng.gauss, self.spec.position_noise_m, self.spec.attitude_noise_rad
        position = (p[0] + sp * g(0.0, 1.0), p[1] + sp * g(0.0, 1.0), p[2] + sp * g(0.0, 1.0))
        return position, _rotated(attitude, (sa * g(0.0, 1.0), sa * g(0.0, 1.0),
                                             sa * g(0.0, 1.0)))


def _rotated(q: Quaternion, angle: Vector3) -> Quaternion:
    """``q`` followed by a small body rotation by the rotation vector ``angle`` [rad]."""
    ex, ey, ez = (a / 2 for a in angle)
    ew = math.sqrt(max(0.0, 1.0 - ex * ex - ey * ey - ez * ez))
    w, x, y, z = q
    return (w * ew - x * ex - y * ey - z * ez, w * ex + x * ew + y * ez - z * ey,
            w * ey - x * ez + y * ew + z * ex, w * ez + x * ey - y * ex + z * ew)
