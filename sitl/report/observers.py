"""The observers' view of a run: what each run flew (:class:`RunInfo`, from its metrics) and the
lumped disturbance its position observers really estimate, rebuilt from the log with the
controller's own model (:func:`lumped_disturbance`, Eq. 2, 6 and 11). Numbers only."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from autopilot.build import AutopilotSetup
from autopilot.control.gains import OBSERVER_INPUTS
from autopilot.control.position import thrust_acceleration
from autopilot.control.registry import ControllerKind
from sitl.report.timeseries import ANGLES, AXES_XYZ, ROTORS, Timeseries, column
from sitl_common.airframe import VehicleParams, rotor_wrench

OBSERVER_CONTROLLERS = frozenset({ControllerKind.COMPOSITE.value})  # their laws use the HSMOs


@dataclass(frozen=True)
class RunInfo:
    """What a run flew, as far as its figures need to know: the controller (a ControllerKind
    name; None: unknown), the controller's model of the vehicle (the mass and drag its
    observers use; None: unknown) and what its position observers are fed (the gain file's
    ``observer_input``: "commanded", the default, or "applied")."""

    controller: str | None = None
    model: VehicleParams | None = None
    observer_input: str = "commanded"
    crashed_at_s: float | None = None  # when the plant saw it crash (sitl_common.outcome)

    @property
    def uses_observers(self) -> bool:
        """Whether the run's control law uses the HSMO outputs (F_hat in Eq. 21, the estimated
        de/dt and D_hat in Eq. 23-24): only then are its estimates drawn. The traditional
        baseline logs its observers' estimates but flies without them, the PID has none, and
        an unknown controller draws none."""
        return self.controller in OBSERVER_CONTROLLERS


def flown_with(setup: AutopilotSetup) -> dict[str, Any]:
    """What a run's metrics keep of its autopilot setup for the figures (:func:`run_info`):
    the controller's model of the vehicle (every number of its file; the plant's may differ,
    ``--vehicle``) and, for an HSMO controller, what its position observers are fed."""
    return {"model": asdict(setup.model),
            "observer_input": getattr(setup.gains, "observer_input", None)}


def run_info(label: str, metrics: Mapping[str, Any] | None = None) -> RunInfo:
    """A run's :class:`RunInfo` from its metrics.json entry (``controller``, ``model``,
    ``observer_input``, ``crashed_at_s``, which `sitl run` writes); without a controller there, a
    label that is a controller's name is taken as the controller (`sitl run` names each
    flight's folder, the label of `sitl report`, after its controller)."""
    m = metrics or {}
    controller = m.get("controller")
    if not isinstance(controller, str):
        controller = label if label in ControllerKind.names() else None
    model = None
    raw = m.get("model")
    if isinstance(raw, Mapping):
        try:
            model = VehicleParams(**raw)
        except TypeError:  # an older or hand-edited entry: the lumped curve is left out
            model = None
    observer_input = m.get("observer_input")
    if observer_input not in OBSERVER_INPUTS:
        observer_input = "commanded"
    crashed = m.get("crashed_at_s")
    return RunInfo(controller, model, observer_input,
                   float(crashed) if isinstance(crashed, int | float) else None)


def _estimated_attitude(ts: Timeseries) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Roll, pitch and yaw as the controller saw them: the estimator's (``*_hat``) if logged,
    else the truth (the truth estimator hands the controller the plant's own)."""
    angles = [column(ts, f"{a}_hat") for a in ANGLES]
    if any(a is None for a in angles):
        angles = [column(ts, a) for a in ANGLES]
    if any(a is None for a in angles):
        return None
    return angles[0], angles[1], angles[2]  # type: ignore[return-value]


def observer_acceleration(ts: Timeseries, model: VehicleParams,
                          observer_input: str = "commanded") -> list[np.ndarray] | None:
    """The virtual acceleration a_obs the position HSMOs were fed at each logged tick (the a_u
    in their known input u = -k_t/m v + a_u, Eq. 11-13), rebuilt from the log as
    :class:`~autopilot.control.hsmo_controller.HsmoController` forms it:

    * ``commanded``: Eq. 21's a_u after the tilt limit, found as Eq. 5 applied to the attitude
      reference and lift Eq. 7 made of it (phid, thetad, U_L_cmd at the controller's heading).
      Eq. 7 inverts Eq. 5 exactly, so inside the tilt limit this is the logged a_u (which is
      before the limit); without those columns, the logged a_u.
    * ``applied``: Eq. 5 at the controller's attitude with the lift the limited rotor
      commands give (Eq. 1, the model's lift coefficient).

    None when the columns needed are missing."""
    attitude = _estimated_attitude(ts)
    n = len(ts.get("t", ()))
    if observer_input == "applied":
        found = [column(ts, f"{w}_cmd") for w in ROTORS]
        omegas = [w for w in found if w is not None]
        if attitude is None or len(omegas) < len(ROTORS):
            return None
        w1, w2, w3, w4 = omegas
        lift = [rotor_wrench(model, (float(w1[k]), float(w2[k]), float(w3[k]), float(w4[k])))[0]
                for k in range(n)]
        roll, pitch, yaw = attitude
    else:
        ref = [column(ts, c) for c in ("phid", "thetad", "U_L_cmd")]
        if attitude is None or any(c is None for c in ref):
            logged = [column(ts, f"a_{a}u") for a in AXES_XYZ]
            return None if any(c is None for c in logged) else logged  # type: ignore[return-value]
        roll, pitch, lift = ref  # type: ignore[assignment]
        yaw = attitude[2]
    rows = [thrust_acceleration(float(roll[k]), float(pitch[k]), float(yaw[k]), float(lift[k]),
                                model.mass, model.gravity) for k in range(n)]
    return [np.array([r[i] for r in rows]) for i in range(3)]


def lumped_disturbance(ts: Timeseries, model: VehicleParams,
                       observer_input: str = "commanded") -> dict[str, np.ndarray]:
    """The lumped disturbance force [N] the position HSMOs estimate, per axis, from the log.

    The position observer (Eq. 11-13, :mod:`autopilot.control.hsmo`) models the velocity as
    Eq. 2 and 6 do, dv/dt = -k_t/m v + a_u + F/m, with the a_u it is fed
    (:func:`observer_acceleration`), and its z2 converges to F/m (F_hat = m z2). What it
    estimates is therefore

        F_lumped = m dv/dt + k_t v - m a_obs

    everything its known input does not explain: the external force F_d, the drag it does not
    model, and with the default ``commanded`` input the attitude loop's tracking error (the
    tilt asked for is not yet the tilt flown) and rotor saturation. dv/dt is the forward
    difference of the plant's velocity over each logged interval: the observer holds u_k from
    tick k to tick k+1 (explicit Euler), as the plant holds the rotor speeds of tick k. m and
    k_t are the controller's model (the numbers the observer uses). The last sample is NaN.
    Empty when the log lacks the velocity or the commands."""
    t = np.asarray(ts.get("t", np.empty(0)), dtype=float)
    vel = [v for v in (column(ts, f"v{a}") for a in AXES_XYZ) if v is not None]
    if t.size < 2 or len(vel) < len(AXES_XYZ):
        return {}
    a_obs = observer_acceleration(ts, model, observer_input)
    if a_obs is None:
        return {}
    out: dict[str, np.ndarray] = {}
    for a, v, acc in zip(AXES_XYZ, vel, a_obs, strict=True):
        dv = np.full(t.size, np.nan)
        dv[:-1] = np.diff(v) / np.diff(t)
        out[a] = model.mass * dv + model.drag_coefficient * v - model.mass * acc
    return out
