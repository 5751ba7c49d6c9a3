"""The controller conformance kit: a controller class checked against the contract of
:class:`autopilot.control.interface.Controller`, that contract and nothing more (what one
controller law does beyond it, such as which signals it logs or how its observers converge,
belongs in that controller's own tests).

Run it on a class of one's own without writing a test::

    python -m autopilot.control.conformance pkg.module:MyController
    pytest --pyargs autopilot.control.conformance --controller pkg.module:MyController

or from Python: :func:`check_controller` returns the problems found (empty: it conforms),
:func:`assert_conforms` raises :class:`NonConformance` listing them. ``factory(vehicle)`` builds
a fresh controller for a :class:`VehicleParams` (a function, or a class whose constructor takes
the vehicle; a class that declares ``gains_type``, as the interface asks, is built as the flight
stack builds it, ``Class(vehicle, gains_type())``); the kit builds several and never reuses one
across checks except to test ``reset()``. The vehicle is the paper's
(``missions/vehicles/zhao2020_table1.toml``) unless one is given. The checks (each a
:data:`CHECKS` entry), on a grid of states and setpoints (:func:`episodes`) flown open loop with
irregular ticks (a repeated time, a 4 ms tick, a 0.5 s gap), at two tilt limits and periods set
after construction as the flight stack sets them:

* ``names``: ``name`` a non-empty string; ``signal_names`` distinct non-empty strings, not "t";
* ``outputs``: ``update`` returns a ControlOutput of four finite rotor speeds and one finite float
  per signal name (an exception raised is reported here too);
* ``rotor limits``: every rotor speed within [0, ``vehicle.max_rotor_speed``];
* ``tilt limit``: ``attitude_reference()`` a finite unit quaternion, level before the first
  tick, and tilted at most ``tilt_max`` after every tick;
* ``reset``: after ticks that leave state behind, ``reset()``, then the same ticks as a fresh
  controller with the same settings gets: the same outputs and attitude references, exactly;
* ``attitude entry``: a controller with the optional ``update_attitude`` answers every state of
  the grid and every attitude setpoint of :func:`attitude_setpoints` (the same ticks) with valid
  outputs within the rotor limits, and ``attitude_reference()`` is then the setpoint's attitude
  (any tilt). One without it has nothing to check here: attitude offboard is refused for it.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import NamedTuple

from autopilot.control.interface import ATTITUDE_ENTRY, Controller, ControlOutput
from autopilot.estimation.interface import VehicleEstimate
from sitl_common.airframe import VehicleParams, load_vehicle
from sitl_common.config import ConfigError
from sitl_common.missions import shipped
from sitl_common.quaternions import quaternion_from_euler
from sitl_common.setpoints import AttitudeSetpoint, Setpoint

Factory = Callable[[VehicleParams], Controller]
DEFAULT_VEHICLE = "zhao2020_table1"
TILT_TOLERANCE = 1e-6  # rad: rounding of Euler angles through a quaternion, far below a degree
UNIT_TOLERANCE = 1e-6  # | |q| - 1 |
# (tilt_max [deg], period [s]) of the two passes over the grid: set after construction
SETTINGS = ((20.0, 0.001), (45.0, 0.0))
# tick times within an episode [s]: 1 ms ticks, a repeated time, a 4 ms tick, a 0.5 s gap
OFFSETS: tuple[float, ...] = (0.0, 0.001, 0.002, 0.002, 0.003, 0.007, 0.008, 0.009, 0.509,
                              0.510, 0.511, 0.512, *(0.512 + 0.001 * k for k in range(1, 13)))


class Problem(NamedTuple):
    """One way an implementation breaks its contract: which check, and what it saw where."""

    check: str
    message: str

    def __str__(self) -> str:
        return f"{self.check}: {self.message}"


class NonConformance(AssertionError):
    """A controller that breaks the contract; the message lists every problem."""


class Tick(NamedTuple):
    t: float
    state: VehicleEstimate
    setpoint: Setpoint


class Episode(NamedTuple):
    """Constant inputs held over irregular ticks (:data:`OFFSETS`) from time ``start``."""

    label: str
    state: VehicleEstimate
    setpoint: Setpoint

    def ticks(self, start: float) -> list[Tick]:
        return [Tick(start + dt, self.state, self.setpoint) for dt in OFFSETS]


def estimate(position: tuple[float, float, float], velocity: tuple[float, float, float],
             euler: tuple[float, float, float],
             rates: tuple[float, float, float]) -> VehicleEstimate:
    return VehicleEstimate(0, position, velocity, quaternion_from_euler(*euler), euler, rates)


DEG = math.pi / 180.0
STATES = {
    "at rest at 2 m": estimate((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                               (0.0, 0.0, 0.0)),
    "5 m off, climbing, banked 30 deg": estimate((3.0, -4.0, 1.0), (1.0, 0.5, 3.0),
                                                 (30 * DEG, -10 * DEG, 60 * DEG),
                                                 (0.5, -0.3, 0.2)),
    "60 m away": estimate((60.0, -40.0, 5.0), (0.0, 0.0, 0.0), (0.0, 0.0, -90 * DEG),
                          (0.0, 0.0, 0.0)),
    "tilted 60 deg, spinning": estimate((0.0, 1.0, 3.0), (-2.0, 4.0, -1.0),
                                        (-45 * DEG, 45 * DEG, 120 * DEG), (4.0, -3.0, 2.5)),
    "heading 179 deg at 8 m/s": estimate((-10.0, 10.0, 8.0), (-8.0, 0.0, 0.0),
                                         (5 * DEG, 5 * DEG, 179 * DEG), (0.0, 0.0, -0.5)),
    "on the ground": estimate((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                              (0.0, 0.0, 0.0)),
}
SETPOINTS = {
    "hold at 2 m": Setpoint((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0),
    "moving, yaw -179 deg": Setpoint((1.0, -2.0, 3.0), (2.0, 1.0, -0.5), (1.0, -0.5, 0.5),
                                     -179 * DEG, 0.5),
    "40 m sideways": Setpoint((0.0, 40.0, 5.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                              90 * DEG, 0.0),
    "30 m below": Setpoint((0.0, 0.0, -28.0), (0.0, 0.0, -3.0), (0.0, 0.0, -2.0), 0.0, 0.0),
    "40 m above": Setpoint((0.0, 0.0, 42.0), (0.0, 0.0, 3.0), (0.0, 0.0, 2.0), 45 * DEG, -1.0),
}


def attitude_setpoints(vehicle: VehicleParams) -> dict[str, AttitudeSetpoint]:
    """The attitude setpoints the attitude entry is checked against, for ``vehicle`` (its
    hover thrust)."""
    return {
        "level at the hover thrust": AttitudeSetpoint((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                                                      vehicle.hover_thrust),
        "rolled 30 deg, yaw -179 deg, full thrust": AttitudeSetpoint(
            quaternion_from_euler(30 * DEG, 0.0, -179 * DEG), (0.0, 0.0, 0.0), 1.0),
        "pitched 50 deg and turning, no thrust": AttitudeSetpoint(
            quaternion_from_euler(0.0, 50 * DEG, 90 * DEG), (0.5, 0.0, 1.0), 0.0),
    }


def episodes() -> list[Episode]:
    """Every state of :data:`STATES` against every setpoint of :data:`SETPOINTS`: within the
    envelope the Protocol names, and far enough apart that a law without a tilt limit or rotor
    limits exceeds them."""
    return [Episode(f"{s} / {p}", state, sp) for s, state in STATES.items()
            for p, sp in SETPOINTS.items()]


class Record(NamedTuple):
    """One tick as the kit saw it."""

    where: str  # the episode, the tick and the settings, for messages
    tilt_max: float  # rad, the controller's at the tick
    output: object  # what update returned (an exception it raised)
    attitude: object  # attitude_reference() after it (None when update raised)


def fresh(factory: Factory, vehicle: VehicleParams, tilt_max_deg: float,
          period: float) -> Controller:
    """A new controller with the settings set after construction, as the flight stack does."""
    controller = factory(vehicle)
    controller.tilt_max = math.radians(tilt_max_deg)
    controller.period = period
    return controller


def fly(controller: Controller, ticks: Sequence[Tick], label: str) -> Iterator[Record]:
    """``update`` at each tick, and the attitude reference after it."""
    tilt_max = controller.tilt_max
    for k, tick in enumerate(ticks):
        where = (f"'{label}' tick {k} (t = {tick.t:.3f} s, tilt_max "
                 f"{math.degrees(tilt_max):.0f} deg, period {controller.period} s)")
        try:
            out: object = controller.update(tick.t, tick.state, tick.setpoint)
            attitude: object = controller.attitude_reference()
        except Exception as e:  # a contract broken by raising: reported, not propagated
            out, attitude = e, None
        yield Record(where, tilt_max, out, attitude)


class Run:
    """One controller factory under test, its vehicle, and the grid flown once for the
    checks that read it."""

    def __init__(self, factory: Factory, vehicle: VehicleParams) -> None:
        self.factory = with_default_gains(factory)
        self.vehicle = vehicle
        self._records: list[Record] | None = None

    @property
    def records(self) -> list[Record]:
        """Every episode flown on a fresh controller, at each of :data:`SETTINGS`, from 3 s."""
        if self._records is None:
            records: list[Record] = []
            for tilt_deg_max, period in SETTINGS:
                for episode in episodes():
                    c = fresh(self.factory, self.vehicle, tilt_deg_max, period)
                    records += fly(c, episode.ticks(3.0), episode.label)
            self._records = records
        return self._records


# --------------------------------------------------------------------------- the checks


def check_names(c: object) -> list[str]:
    """``name`` and ``signal_names`` of a controller (or an estimator: the same rule)."""
    name, names = getattr(c, "name", None), getattr(c, "signal_names", None)
    if not isinstance(name, str) or not name:
        return [f"name is {name!r}, not a non-empty string"]
    if not isinstance(names, tuple) or not all(isinstance(n, str) and n for n in names):
        return [f"signal_names is {names!r}, not a tuple of non-empty strings"]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        return [f"signal names given twice: {', '.join(twice)}"]
    if "t" in names:
        return ["signal name 't' is the log's time column"]
    return []


def _output_problem(out: object, n_signals: int) -> str | None:
    if isinstance(out, Exception):
        return f"update raised {type(out).__name__}: {out}"
    if not isinstance(out, ControlOutput):
        return f"update returned a {type(out).__name__}, not a ControlOutput"
    speeds, signals = out
    if not isinstance(speeds, tuple) or len(speeds) != 4:
        return f"rotor_speeds is {speeds!r}, not a tuple of four"
    if not isinstance(signals, tuple) or len(signals) != n_signals:
        got = len(signals) if isinstance(signals, tuple) else repr(signals)
        return f"{got} signals for {n_signals} signal names"
    for i, w in enumerate(speeds):
        if not is_finite(w):
            return f"rotor speed {i + 1} is {w!r}, not a finite number"
    for i, v in enumerate(signals):
        if not is_finite(v):
            return f"signal {i} is {v!r}, not a finite number"
    return None


def is_finite(x: object) -> bool:
    return isinstance(x, float | int) and not isinstance(x, bool) and math.isfinite(x)


def check_outputs(run: Run) -> list[str]:
    n_signals = len(run.factory(run.vehicle).signal_names)
    return first_problem((r.where, _output_problem(r.output, n_signals)) for r in run.records)


def check_rotor_limits(run: Run) -> list[str]:
    w_max = run.vehicle.max_rotor_speed

    def problem(out: object) -> str | None:
        if not isinstance(out, ControlOutput) or not isinstance(out.rotor_speeds, tuple):
            return None  # the outputs check says what is wrong
        for i, w in enumerate(out.rotor_speeds):
            if is_finite(w) and not 0.0 <= w <= w_max:
                return f"rotor speed {i + 1} = {w:.6g} rad/s, outside [0, {w_max:.6g}]"
        return None

    return first_problem((r.where, problem(r.output)) for r in run.records)


def tilt_deg(q: object) -> float | None:
    """The tilt [deg] of a finite unit quaternion (w, x, y, z): its body z axis from world z;
    None for anything else."""
    if (not isinstance(q, tuple) or len(q) != 4 or not all(is_finite(v) for v in q)
            or abs(math.sqrt(sum(v * v for v in q)) - 1.0) > UNIT_TOLERANCE):
        return None
    w, x, y, z = q
    cos_tilt = (w * w - x * x - y * y + z * z) / (w * w + x * x + y * y + z * z)
    return math.degrees(math.acos(max(-1.0, min(1.0, cos_tilt))))


def _attitude_problem(q: object, tilt_max: float) -> str | None:
    tilt = tilt_deg(q)
    if tilt is None:
        return f"attitude_reference() is {q!r}, not a finite unit quaternion (w, x, y, z)"
    if tilt > math.degrees(tilt_max + TILT_TOLERANCE):
        return (f"attitude reference tilted {tilt:.2f} deg, beyond tilt_max "
                f"{math.degrees(tilt_max):.2f} deg")
    return None


def check_tilt_limit(run: Run) -> list[str]:
    """Level before the first tick, within ``tilt_max`` after every one."""
    q = run.factory(run.vehicle).attitude_reference()
    tilt = tilt_deg(q)
    if tilt is None or tilt > math.degrees(TILT_TOLERANCE):
        return [f"before the first update, attitude_reference() is {q!r}: not level"]
    return first_problem((r.where, None if r.attitude is None else
                   _attitude_problem(r.attitude, r.tilt_max)) for r in run.records)


def check_reset(run: Run) -> list[str]:
    """Each pass of :data:`SETTINGS`: one controller flies every episode (from t = 3 s, one
    after another, :func:`_fly_all`), resets, and flies them again from t = 100 s; a fresh one
    flies the same from t = 100 s. Every tick of the two must be the same."""
    for tilt_deg_max, period in SETTINGS:
        used = fresh(run.factory, run.vehicle, tilt_deg_max, period)
        other = fresh(run.factory, run.vehicle, tilt_deg_max, period)
        for _ in _fly_all(used, 3.0):
            pass
        used.reset()
        q_used, q_fresh = used.attitude_reference(), other.attitude_reference()
        if not _same(q_used, q_fresh):
            return [f"after reset() the attitude reference is {q_used!r}, a fresh "
                    f"controller's {q_fresh!r}"]
        for a, b in zip(_fly_all(used, 100.0), _fly_all(other, 100.0), strict=True):
            difference = _difference(a, b, other.signal_names)
            if difference:
                return [f"after reset(), {a.where}: {difference}"]
    return []


def check_attitude_entry(run: Run) -> list[str]:
    """``update_attitude`` (when the controller has it) on every state and attitude setpoint,
    at each of :data:`SETTINGS`, over the ticks of :data:`OFFSETS`."""
    probe = run.factory(run.vehicle)
    if not callable(getattr(probe, ATTITUDE_ENTRY, None)):
        return []
    n_signals, w_max = len(probe.signal_names), run.vehicle.max_rotor_speed

    def problem(out: object, q: object, sp: AttitudeSetpoint) -> str | None:
        wrong = _output_problem(out, n_signals)
        if wrong is not None:
            return wrong.replace("update ", f"{ATTITUDE_ENTRY} ", 1)
        assert isinstance(out, ControlOutput)
        for i, w in enumerate(out.rotor_speeds):
            if not 0.0 <= w <= w_max:
                return f"rotor speed {i + 1} = {w:.6g} rad/s, outside [0, {w_max:.6g}]"
        if tilt_deg(q) is None:
            return f"attitude_reference() is {q!r}, not a finite unit quaternion"
        assert isinstance(q, tuple)
        if abs(sum(a * b for a, b in zip(q, sp.attitude, strict=True))) < 1.0 - UNIT_TOLERANCE:
            return f"attitude_reference() is {q!r}, the setpoint's {sp.attitude!r}"
        return None

    def ticks() -> Iterator[tuple[str, str | None]]:
        for tilt_deg_max, period in SETTINGS:
            for s, state in STATES.items():
                for label, sp in attitude_setpoints(run.vehicle).items():
                    c = fresh(run.factory, run.vehicle, tilt_deg_max, period)
                    for k, dt in enumerate(OFFSETS):
                        where = (f"'{s} / {label}' tick {k} (tilt_max {tilt_deg_max:.0f} deg, "
                                 f"period {period} s)")
                        try:
                            out: object = c.update_attitude(3.0 + dt, state, sp)
                            q: object = c.attitude_reference()
                        except Exception as e:  # reported, not propagated
                            out, q = e, None
                        yield where, problem(out, q, sp)

    return first_problem(ticks())


def _fly_all(controller: Controller, start: float) -> Iterator[Record]:
    """Every episode, one after another (1 s apart), on one controller; the last of
    :func:`episodes` first, far from its setpoint, so what a reset kept shows at once."""
    for k, episode in enumerate(reversed(episodes())):
        yield from fly(controller, episode.ticks(start + k), episode.label)


def _difference(a: Record, b: Record, names: Sequence[str]) -> str | None:
    """What differs between a reset controller's tick and a fresh one's (None: nothing): the
    first rotor speed, signal (``names``) or attitude reference that is not the same."""
    if isinstance(a.output, Exception) or isinstance(b.output, Exception):
        if repr(a.output) == repr(b.output):
            return None
        return f"update gives {a.output!r}, a fresh controller's {b.output!r}"
    if not isinstance(a.output, tuple) or not isinstance(b.output, tuple):
        return None if _same(a.output, b.output) else "update returns another output"
    pairs = [(f"rotor speed {i + 1}", x, y) for i, (x, y) in
             enumerate(zip(a.output[0], b.output[0], strict=False))]
    pairs += [(f"signal {n!r}", x, y) for n, x, y in
              zip(names, a.output[1], b.output[1], strict=False)]
    pairs.append(("the attitude reference", a.attitude, b.attitude))
    for what, x, y in pairs:
        if not _same(x, y):
            return f"{what} is {x!r}, a fresh controller's {y!r}"
    return None


def _same(a: object, b: object) -> bool:
    """Equal, with NaN equal to NaN (a NaN is the outputs check's to report)."""
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def first_problem(found: Iterator[tuple[str, str | None]]) -> list[str]:
    """The first problem of the ticks (``where: what``), with how many ticks had one."""
    problems = [(where, p) for where, p in found if p is not None]
    if not problems:
        return []
    where, what = problems[0]
    more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
    return [f"{where}: {what}{more}"]


CHECKS: dict[str, Callable[[Run], list[str]]] = {
    "names": lambda run: check_names(run.factory(run.vehicle)),
    "outputs": check_outputs,
    "rotor limits": check_rotor_limits,
    "tilt limit": check_tilt_limit,
    "reset": check_reset,
    "attitude entry": check_attitude_entry,
}


# --------------------------------------------------------------------------- running it


def default_vehicle() -> VehicleParams:
    return load_vehicle(shipped("vehicles", DEFAULT_VEHICLE))


def with_default_gains(factory: Factory) -> Factory:
    """A controller class that declares its gains (``gains_type``, as the interface asks) is
    built as the flight stack builds it, ``Class(vehicle, gains_type())`` (its defaults); any
    other factory is called with the vehicle alone."""
    gains_type = getattr(factory, "gains_type", None)
    if isinstance(factory, type) and isinstance(gains_type, type):
        cls: Callable[..., Controller] = factory
        return lambda vehicle: cls(vehicle, gains_type())
    return factory


def check_controller(factory: Factory, vehicle: VehicleParams | None = None,
                     checks: Sequence[str] = tuple(CHECKS)) -> list[Problem]:
    """The contract's problems of the controllers ``factory(vehicle)`` builds (the module
    docstring), in the order of :data:`CHECKS`; empty when it conforms. A factory that raises
    is one problem."""
    run = Run(factory, vehicle or default_vehicle())
    problems = []
    for check in checks:
        try:
            found = CHECKS[check](run)
        except Exception as e:  # building it, or reset(), raised
            found = [f"{type(e).__name__}: {e}"]
        problems += [Problem(check, message) for message in found]
    return problems


def assert_conforms(factory: Factory, vehicle: VehicleParams | None = None) -> None:
    """:class:`NonConformance` listing the problems, unless there are none."""
    problems = check_controller(factory, vehicle)
    if problems:
        name = getattr(factory, "__qualname__", repr(factory))
        lines = "".join(f"\n  {p}" for p in problems)
        raise NonConformance(f"{name} breaks the Controller contract:{lines}")


def load_factory(spec: str) -> Factory:
    """The object a ``module:attribute`` string names (``pkg.module:Class``, an attribute path
    may be dotted), imported with importlib; a ConfigError saying why otherwise."""
    module_name, colon, attribute = spec.partition(":")
    if not colon or not module_name or not attribute:
        raise ConfigError(f"--controller {spec!r}: expected module:Class (e.g. pkg.ctl:MyCtl)")
    try:
        obj: object = importlib.import_module(module_name)
    except ImportError as e:
        raise ConfigError(f"--controller {spec!r}: cannot import {module_name}: {e}") from None
    except Exception as e:  # the user's module failed as it ran: an input error, not ours
        raise ConfigError(f"--controller {spec!r}: importing {module_name} failed: "
                          f"{type(e).__name__}: {e}") from None
    for part in attribute.split("."):
        if not hasattr(obj, part):
            raise ConfigError(f"--controller {spec!r}: {module_name} has no {attribute}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise ConfigError(f"--controller {spec!r}: {attribute} is not a class or function")
    return obj


def load_vehicle_arg(arg: str | Path | None) -> VehicleParams:
    """The vehicle a command line names (a file, or a shipped vehicle's name); the default."""
    if arg is None:
        return default_vehicle()
    path = Path(arg)
    return load_vehicle(path if path.is_file() else shipped("vehicles", str(arg)))


def factory_of(spec: str) -> Factory:
    """A built-in controller's name (with its gain family's defaults), or ``module:Class``
    (:func:`load_factory`)."""
    if ":" in spec and spec.split(":", 1)[0].endswith(".py"):  # file.py:Class, as sitl run
        from autopilot.plugins import load_class

        return load_class(spec, "--controller")
    if ":" in spec:
        return load_factory(spec)
    from autopilot.control.registry import ControllerKind, default_gains, make_controller

    kind = ControllerKind.parse(spec, "--controller")
    return lambda vehicle: make_controller(kind, vehicle, default_gains(kind))
