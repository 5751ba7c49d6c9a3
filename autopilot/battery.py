"""The flight battery the autopilot reports: a simple pack drained by the rotors' power.

Simple on purpose: ground stations want plausible numbers (voltage, current, remaining), not an
electrochemical model.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class Battery:
    """A 4S lithium-polymer pack: current from the rotors' mechanical power, voltage from charge.

    Simple on purpose: ground stations want plausible numbers, not an electrochemical model.
    """

    cells: int = 4
    capacity_mah: float = 5000.0
    efficiency: float = 0.7
    consumed_mah: float = 0.0

    def update(self, rotor_power_w: float, dt: float) -> None:
        """Drain the pack for ``dt`` [s] at ``rotor_power_w``: :meth:`current` at the present
        :attr:`voltage`, written out (the flight stack calls this every step)."""
        self.consumed_mah = drained(self.consumed_mah, self.capacity_mah, self.cells,
                                    self.efficiency, rotor_power_w, dt)

    def current(self, rotor_power_w: float) -> float:
        return 0.3 + rotor_power_w / self.efficiency / max(self.voltage, 1.0)

    @property
    def remaining(self) -> float:
        return max(0.0, 1.0 - self.consumed_mah / self.capacity_mah)

    @property
    def cell_voltage(self) -> float:
        return 3.5 + 0.7 * self.remaining

    @property
    def voltage(self) -> float:
        return self.cells * self.cell_voltage


def rotor_power(rotor_fraction: float, armed: bool) -> float:
    """Rough mechanical power [W] of four rotors at a mean throttle (hover ~ 30 W). The throttle
    is taken within [0, 1], as the plant clips rotor commands (a diverging controller's 1e300
    must not overflow here)."""
    if not armed:
        return 0.0
    # min(max(f, 0.0), 1.0) as the builtins decide it (a NaN goes through), called every step
    f = 0.0 if 0.0 > rotor_fraction else rotor_fraction
    f = 1.0 if 1.0 < f else f
    return 4 * 110.0 * (f * f * f)  # multiplied, not pow: compiled code computes the same


def drained(consumed_mah: float, capacity_mah: float, cells: int, efficiency: float,
            rotor_power_w: float, dt: float) -> float:
    """The charge consumed [mAh] after ``dt`` [s] more at ``rotor_power_w``: :meth:`Battery.
    update`'s arithmetic, a function of floats so that the compiled segments of the in-process
    loop (:mod:`sitl.segments`) drain the pack with this very source."""
    # max(0.0, r) and max(v, 1.0) as the builtins decide them (the first unless the second
    # is greater), without their calls
    remaining = 1.0 - consumed_mah / capacity_mah
    remaining = remaining if remaining > 0.0 else 0.0
    voltage = cells * (3.5 + 0.7 * remaining)
    voltage = 1.0 if 1.0 > voltage else voltage
    current = 0.3 + rotor_power_w / efficiency / voltage
    return consumed_mah + current * dt / 3.6
