"""The full control chain of Zhao et al. (2020), one ``update(t, state, setpoint)`` per tick.

estimate -> setpoint -> position HSMOs (Eq. 11-13) and CNDI (Eq. 21) -> tilt limit
(MPC_TILTMAX_AIR, :func:`autopilot.control.position.limit_tilt`) -> attitude reference and lift
(Eq. 7) -> attitude HSMOs (Eq. 17-19) and CNTSM (Eq. 22-24) -> rotor speeds (Eq. 25, with
yaw given up first when the rotors saturate), limited to [0, omega_max].

The tilt limit is the flight envelope's, not the paper's: Eq. 7 turns any a_u into an
attitude, up to flipping over. A limited a_u is what the position observers are fed as the
"commanded" input (the attitude loop is asked for it, not for the unreachable one), so the
disturbance estimate does not wind up while the tilt is limited. Within the limit, and in the
paper's experiment (its a_u tilts at most 52 deg, inside the 60 deg its scenario flies with),
nothing changes. The logged a_u is Eq. 21's, before the limit.

``composite=False`` gives the paper's "traditional" baseline (Section 4.1): the same loops
without the disturbance estimates F_hat and D_hat, with the attitude-error rate from a plain
backward-difference differentiator (the paper used MATLAB's derivative block). The observers
still run, so their estimates are logged for comparison, but the baseline does not use them.
"""

from __future__ import annotations

from collections.abc import Sequence

from autopilot.control.attitude import (
    body_torque,
    cntsm_virtual_torque,
    known_dynamics,
    virtual_torque,
)
from autopilot.control.gains import Gains
from autopilot.control.hsmo import Hsmo
from autopilot.control.interface import ControlOutput
from autopilot.control.mixer import allocate
from autopilot.control.position import (
    attitude_reference,
    cndi_acceleration,
    limit_tilt,
    thrust_acceleration,
)
from autopilot.estimation.interface import VehicleEstimate
from autopilot.navigation.setpoint import Setpoint
from autopilot.settings import FlightSettings
from sitl.common.airframe import VehicleParams, rotor_wrench
from sitl.common.frames import Vector3, wrap_pi

SIGNAL_NAMES = tuple((
    "xd yd zd psid vxd vyd vzd axd ayd azd a_xu a_yu a_zu phid thetad U_L_cmd "
    "tau_x_cmd tau_y_cmd tau_z_cmd w1_cmd w2_cmd w3_cmd w4_cmd Fdx_hat Fdy_hat Fdz_hat "
    "e_phi e_theta e_psi edot_phi_hat edot_theta_hat edot_psi_hat DA1_hat DA2_hat DA3_hat "
    "sigma1 sigma2 sigma3"
).split())


class HsmoController:
    """Composite HSMO controller (or the traditional baseline) for one vehicle model."""

    signal_names = SIGNAL_NAMES

    def __init__(self, vehicle: VehicleParams, gains: Gains, composite: bool = True,
                 tilt_max: float = FlightSettings().tilt_max) -> None:
        self.vehicle = vehicle
        self.composite = composite
        self.tilt_max = tilt_max  # rad, MPC_TILTMAX_AIR (the flight stack keeps it current)
        at_measurement = gains.observer_start == "measurement"
        n = int(gains.observer_substeps)
        self.position_observers = [Hsmo(g, 1, at_measurement, n) for g in gains.l_po]
        self.attitude_observers = [Hsmo(g, 2, at_measurement, n) for g in gains.l_ao]
        self.gains = gains
        self._last_t: float | None = None
        self._last_error: Vector3 | None = None
        self._yaw_unwrapped: float | None = None
        # (measurement, known input) per observer from the last tick, integrated at this one
        self._pending: list[tuple[Hsmo, float, float]] = []
        self._last_omega: tuple[float, float, float, float] | None = None  # for the slew limit

    @property
    def name(self) -> str:
        return "composite" if self.composite else "traditional"

    @property
    def gains(self) -> Gains:
        return self._gains

    @gains.setter
    def gains(self, gains: Gains) -> None:
        """Change gains between ticks (takes effect on the next update), observers kept."""
        self._gains = gains
        at_measurement = gains.observer_start == "measurement"
        for obs, g in zip(self.position_observers, gains.l_po, strict=True):
            obs.set_gain(g)
            obs.start_at_measurement = at_measurement
            obs.substeps = int(gains.observer_substeps)
        for obs, g in zip(self.attitude_observers, gains.l_ao, strict=True):
            obs.set_gain(g)
            obs.start_at_measurement = at_measurement
            obs.substeps = int(gains.observer_substeps)

    def reset(self) -> None:
        """Forget the observers' state (while idle on the ground, where the ground reaction
        would otherwise wind the disturbance estimates up)."""
        for obs in (*self.position_observers, *self.attitude_observers):
            obs.initialised = False
            obs.z1 = obs.z2 = obs.z3 = 0.0
        self._last_t = None
        self._last_error = None
        self._yaw_unwrapped = None
        self._pending = []
        self._last_omega = None

    def _slew(self, omega: tuple[float, float, float, float],
              dt: float) -> tuple[float, float, float, float]:
        """The rotor-speed commands moved at most ``rotor_slew * dt`` from the last tick's
        (no limit when rotor_slew is 0, or on the first tick)."""
        slew = self._gains.rotor_slew
        last = self._last_omega
        if slew > 0.0 and last is not None and dt > 0.0:
            step = slew * dt
            omega = tuple(min(max(w, p - step), p + step)  # type: ignore[assignment]
                          for w, p in zip(omega, last, strict=True))
        self._last_omega = omega
        return omega

    def _continuous_yaw(self, yaw: float) -> float:
        """Measured yaw unwrapped over time, so e_psi never jumps by 2 pi."""
        if self._yaw_unwrapped is None:
            self._yaw_unwrapped = yaw
        else:
            self._yaw_unwrapped += wrap_pi(yaw - self._yaw_unwrapped)
        return self._yaw_unwrapped

    def _advance_observers(self, dt: float) -> None:
        """Explicit Euler over the last interval, measurement and input from its start."""
        if dt > 0:
            for obs, y, u in self._pending:
                obs.update(y, u, dt)
        else:
            for obs, y, _ in self._pending:
                if not obs.initialised:
                    obs.reset(y)

    def update(self, t: float, state: VehicleEstimate, sp: Setpoint) -> ControlOutput:
        v, g = self.vehicle, self._gains
        dt = 0.0 if self._last_t is None else t - self._last_t
        self._advance_observers(dt)
        roll, pitch, yaw_wrapped = state.euler
        yaw = self._continuous_yaw(yaw_wrapped)

        # Position loop: Eq. 21 with the HSMO estimates F_hat = m z2 (Eq. 11-13).
        e_p = tuple(p - pd for p, pd in zip(state.position, sp.position, strict=True))
        e_v = tuple(vv - vd for vv, vd in zip(state.velocity, sp.velocity, strict=True))
        f_hat = tuple(v.mass * obs.z2 for obs in self.position_observers)
        f_used = f_hat if self.composite else (0.0, 0.0, 0.0)
        a_u = cndi_acceleration(e_p, e_v, state.velocity, sp.acceleration, f_used, g.k_p1,
                                g.k_p2, v.mass, v.drag_coefficient)
        # Eq. 7 within the tilt limit: attitude reference and lift (with the measured heading).
        a_ref = limit_tilt(a_u, v.gravity, self.tilt_max)
        roll_d, pitch_d, lift = attitude_reference(a_ref, yaw_wrapped, v.mass, v.gravity)

        # Attitude loop: errors, HSMO estimates (Eq. 17-19), CNTSM (Eq. 22-23), Eq. 24.
        e_att = (roll - roll_d, pitch - pitch_d, yaw - sp.yaw)
        if self.composite:
            e_dot = tuple(obs.z2 for obs in self.attitude_observers)
            d_hat = tuple(obs.z3 for obs in self.attitude_observers)
        else:
            prev = self._last_error
            e_dot = ((0.0, 0.0, 0.0) if prev is None or dt <= 0 else
                     tuple((e - ep) / dt for e, ep in zip(e_att, prev, strict=True)))
            d_hat = (0.0, 0.0, 0.0)
        f_a = known_dynamics(roll, pitch, state.angular_rate, v.inertia)
        virtual, sigma = [], []
        for i in range(3):
            tau_i, s_i = cntsm_virtual_torque(e_att[i], e_dot[i], f_a[i], d_hat[i], g.c[i],
                                              g.m[i], g.n[i], g.k[i], g.phi[i])
            virtual.append(tau_i)
            sigma.append(s_i)
        torque = body_torque(virtual, roll, pitch, v.inertia)

        # Eq. 25 with rotor limits, then what the limited rotors really apply (Eq. 1).
        omega = self._slew(allocate(v, lift, *torque), dt)
        lift_applied, *torque_applied = rotor_wrench(v, omega)
        a_applied = thrust_acceleration(roll, pitch, yaw_wrapped, lift_applied, v.mass, v.gravity)
        virtual_applied = virtual_torque(torque_applied, roll, pitch, v.inertia)

        # Observer inputs over the coming interval (Eq. 11-13, 17-19): the virtual controls as
        # commanded (the paper: the observers then estimate the lumped disturbance, attitude-loop
        # lag included) or as the limited rotors really apply them at the measured attitude.
        a_obs: Sequence[float]
        virtual_obs: Sequence[float]
        if g.observer_input == "commanded":
            a_obs, virtual_obs = a_ref, virtual
        else:
            a_obs, virtual_obs = a_applied, virtual_applied
        self._pending = [
            (obs, state.velocity[i], -v.drag_coefficient / v.mass * state.velocity[i]
             + a_obs[i])
            for i, obs in enumerate(self.position_observers)
        ] + [
            (obs, e_att[i], virtual_obs[i] + f_a[i])
            for i, obs in enumerate(self.attitude_observers)
        ]
        self._last_t = t
        self._last_error = e_att  # type: ignore[assignment]

        signals = (
            *sp.position, sp.yaw, *sp.velocity, *sp.acceleration, *a_u, roll_d, pitch_d,
            lift, *torque, *omega, *f_hat, *e_att,
            *(obs.z2 for obs in self.attitude_observers),
            *(obs.z3 for obs in self.attitude_observers), *sigma,
        )
        return ControlOutput(omega, signals)  # type: ignore[arg-type]
