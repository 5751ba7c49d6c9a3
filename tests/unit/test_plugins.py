"""Plug-ins from outside the repository (autopilot/plugins.py): controllers, estimators and
trajectories named ``pkg.module:Class`` or ``file.py:Class``, their gains as parameters, and
every bad spec a one-line error naming the option or file and key (exit 2 on a command line).
The worked example is examples/ (README, "Your own controller")."""

from __future__ import annotations

import math
import sys
import textwrap
from pathlib import Path

import pytest

from autopilot.__main__ import main as autopilot_main
from autopilot.build import build_stack, load_setup
from autopilot.commander.commander import Commander
from autopilot.control.gains import load_gains
from autopilot.control.registry import PluginController, parse_controller
from autopilot.estimation.registry import check_estimator, make_estimator, reads_truth
from autopilot.estimation.truth import TruthEstimator
from autopilot.flight_stack import FlightStack
from autopilot.navigation.trajectory import load_trajectory
from autopilot.plugins import absolute_spec, is_spec, load_class
from autopilot.wiring import parameter_table
from sitl.cli import main as sitl_main
from sitl.sweep import load_sweep
from sitl_common.airframe import load_vehicle
from sitl_common.config import ConfigError
from sitl_common.frames import Home
from sitl_common.scenario import load_scenario
from tests.paths import ROOT, SCENARIO, VEHICLE

EXAMPLES = ROOT / "examples"
FIGURE_EIGHT = EXAMPLES / "figure_eight.toml"
SE3 = f"{EXAMPLES / 'se3_controller.py'}:Se3Controller"
GOOD = '''
from dataclasses import dataclass
from autopilot.control.interface import ControlOutput
from autopilot.parameters import param

WARMED = []

@dataclass(frozen=True)
class HoverGains:
    name: str = "hover"
    scale: float = param(1.0, "HOV_SCALE", min=0.5, max=1.5, doc="Share of the weight")

class Hover:
    """Hover thrust only."""
    name = "hover"
    gains_type = HoverGains
    param_prefix = "HOV_"
    signal_names = ("U_L_cmd",)

    def __init__(self, vehicle, gains=None):
        self.vehicle, self.gains, self.tilt_max, self.period = vehicle, gains, 0.7, 0.0

    def set_gains(self, gains):
        self.gains = gains

    def warm_up(self):
        WARMED.append(self)

    def reset(self):
        pass

    def update(self, t, state, sp):
        w = self.vehicle.hover_rotor_speed
        return ControlOutput((w, w, w, w), (0.0,))
'''


def plugin(tmp_path: Path, source: str, name: str = "mine.py") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(source))
    return path


def test_a_spec_is_module_colon_class_or_file_colon_class() -> None:
    assert is_spec("pkg.module:Class") and is_spec("dir/file.py:Class")
    assert not is_spec("composite") and not is_spec("a.csv") and not is_spec("x:1bad")
    assert absolute_spec("f.py:C", Path("/base")) == f"{Path('/base/f.py').resolve()}:C"
    assert absolute_spec("pkg.mod:C", Path("/base")) == "pkg.mod:C"


def test_a_module_on_sys_path_and_a_file_name_the_same_class(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    plugin(tmp_path, GOOD, "hover_pkg_mod.py")
    monkeypatch.syspath_prepend(str(tmp_path))
    by_module = parse_controller("hover_pkg_mod:Hover")
    by_file = parse_controller("hover_pkg_mod.py:Hover", base=tmp_path)
    assert isinstance(by_module, PluginController) and isinstance(by_file, PluginController)
    assert by_module.cls.__name__ == by_file.cls.__name__ == "Hover"
    assert by_file.label == "hover" and by_file.family == "HoverGains"
    # one file named from two folders is loaded once: one class, one gain type
    again = parse_controller(f"{tmp_path}/sub/../hover_pkg_mod.py:Hover")
    assert isinstance(again, PluginController) and again.cls is by_file.cls


@pytest.mark.parametrize(("source", "spec", "message"), [
    (None, "no_such_module_here:C", "--controller: no module named 'no_such_module_here'"),
    (None, "missing.py:C", "--controller: no such file: "),
    (GOOD, "mine.py:Nope", "--controller: .*/mine.py has no class 'Nope'"),
    ("raise RuntimeError('boom')\n", "mine.py:C", "loading .*mine.py failed: RuntimeError: boom"),
    ("x = (\n", "mine.py:C", "loading .*mine.py failed: SyntaxError"),
    (GOOD.replace("    def set_gains(self, gains):\n        self.gains = gains\n", ""),
     "mine.py:Hover", "Hover is not a controller: it lacks set_gains"),
    (GOOD.replace("gains_type = HoverGains", "gains_type = dict"), "mine.py:Hover",
     "Hover.gains_type must be a dataclass"),
    (GOOD.replace('"HOV_SCALE"', '"XX_SCALE"'), "mine.py:Hover",
     "parameter XX_SCALE of HoverGains does not start with its param_prefix 'HOV_'"),
    (GOOD.replace('param_prefix = "HOV_"', 'param_prefix = "MPC_"').replace(
        '"HOV_SCALE"', '"MPC_SCALE"'), "mine.py:Hover", "param_prefix must be"),
    (GOOD.replace('    name: str = "hover"\n', ""), "mine.py:Hover", "needs a 'name' field"),
])
def test_bad_controller_specs_are_one_line_errors_naming_the_option(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, source: str | None, spec: str,
        message: str) -> None:
    if source is not None:
        plugin(tmp_path, source)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigError, match=message) as caught:
        load_setup(load_scenario(SCENARIO), controller=spec, quiet=True)
    assert "\n" not in str(caught.value) and str(caught.value).startswith("--controller")


def test_a_controller_whose_constructor_fails_is_refused_before_flying(
        tmp_path: Path) -> None:
    path = plugin(tmp_path, GOOD.replace("self.vehicle, self.gains", "1 / 0\n        self.v"))
    with pytest.raises(ConfigError, match=r"--controller: Hover\(vehicle, gains\) fails: "
                                          "ZeroDivisionError"):
        load_setup(load_scenario(SCENARIO), controller=f"{path}:Hover", quiet=True)


def test_command_lines_exit_2_with_one_line(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    assert autopilot_main([str(SCENARIO), "--controller", "nowhere_mod:C", "--no-gcs"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "autopilot: error: --controller: no module named 'nowhere_mod' (is it " \
                  "installed or on PYTHONPATH?)"
    assert sitl_main(["run", str(SCENARIO), "--controllers", "composite,x.py:C", "--out",
                      str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("sitl: error: --controllers: no such file: ") and "\n" not in err
    assert not (tmp_path / "out").exists()
    assert sitl_main(["run", str(SCENARIO), "--estimator", "x.py:E", "--out",
                      str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err.strip().startswith("sitl: error: --estimator: no such file")


def test_a_scenario_names_its_classes_from_its_own_folder(tmp_path: Path) -> None:
    """examples/figure_eight.toml: controller, trajectory and gain file by relative paths."""
    setup = load_setup(load_scenario(FIGURE_EIGHT), quiet=True)
    assert isinstance(setup.kind, PluginController) and setup.kind.label == "se3"
    assert setup.gains_file == EXAMPLES / "se3_gains.toml"
    assert type(setup.gains).__name__ == "Se3Gains" and setup.gains.k_x == 12.8
    assert type(setup.trajectory).__name__ == "FigureEight"
    assert setup.trajectory.duration == math.inf
    # the composite controller of the same scenario takes its own family's file
    composite = load_setup(load_scenario(FIGURE_EIGHT), controller="composite", quiet=True)
    assert composite.gains.name == "paper_sec41"


def test_a_gain_file_names_its_controller_in_family(tmp_path: Path) -> None:
    gains = load_gains(EXAMPLES / "se3_gains.toml")
    assert type(gains).__name__ == "Se3Gains" and gains.name == "se3_table1"
    text = (EXAMPLES / "se3_gains.toml").read_text()
    family = f'family = "{EXAMPLES}/se3_controller.py:Se3Controller"'
    cases = {
        "SE3_KX = 12.8": ("SE3_KX = 12.8\nSE3_KQ = 1.0", "unknown Se3Gains parameter 'SE3_KQ'"),
        "SE3_KV = 4.48 ": ("SE3_KV = -1.0 ", "SE3_KV: -1 N s/m is outside"),
        "SE3_KW = 0.22": ("", "missing SE3_KW"),
        'family = "se3_controller.py:Se3Controller"': ('family = "nope.py:X"',
                                                       "family: no such file"),
    }
    for old, (new, message) in cases.items():
        bad = tmp_path / "bad.toml"
        bad.write_text(text.replace('family = "se3_controller.py:Se3Controller"', family)
                       .replace(old, new) if "family" not in old else text.replace(old, new))
        with pytest.raises(ConfigError, match=message):
            load_gains(bad)
    with pytest.raises(ConfigError, match="'Se3Gains' gains, but the composite controller "
                                          "takes 'hsmo' gains"):
        load_setup(load_scenario(FIGURE_EIGHT), controller="composite",
                   gains=EXAMPLES / "se3_gains.toml", quiet=True)


def test_param_set_reaches_the_controller_through_set_gains_and_never_replaces_it() -> None:
    setup = load_setup(load_scenario(FIGURE_EIGHT), quiet=True)
    stack = build_stack(setup)
    controller = stack.controller
    table = parameter_table(setup, stack)
    assert table.get("SE3_KX") == pytest.approx(12.8) and "CTRL_COMPOSITE" not in table
    assert table.set("SE3_KX", 6.4) is None
    assert stack.controller is controller and controller.gains.k_x == 6.4  # type: ignore
    assert table.set("MPC_TILTMAX_AIR", 30.0) is None
    assert stack.controller is controller
    assert controller.tilt_max == pytest.approx(math.radians(30.0))
    assert table.set("SE3_KX", -1.0) is not None  # out of its declared range: refused


def test_the_flight_stack_changes_nothing_it_is_given() -> None:
    setup = load_setup(load_scenario(FIGURE_EIGHT), quiet=True)
    commander = Commander(setup.settings, setup.home, setup.model)
    controller = PluginController(setup.kind.value, setup.kind.cls)  # type: ignore[union-attr]
    made = controller.cls(setup.model, setup.gains)
    made.tilt_max = 0.123
    before = list(commander.preflight_checks)
    FlightStack(setup.model, made, TruthEstimator(), commander)
    FlightStack(setup.model, made, TruthEstimator(), commander)
    assert commander.preflight_checks == before and made.tilt_max == 0.123
    stack = build_stack(setup)  # the builder wires both, once
    checks = stack.commander.preflight_checks
    assert checks.count(stack.estimator_check) == 1 and len(checks) == len(before) + 1
    assert stack.controller.tilt_max == setup.settings.tilt_max


def test_warm_up_is_each_part_once_and_the_autopilot_may_defer_it(tmp_path: Path) -> None:
    path = plugin(tmp_path, GOOD)
    setup = load_setup(load_scenario(SCENARIO), controller=f"{path}:Hover", quiet=True)
    log = sys.modules[load_class(f"{path}:Hover", "test").__module__].WARMED
    log.clear()
    deferred = build_stack(setup, warm_up=False)
    assert log == []
    deferred.warm_up()
    assert log == [deferred.controller]
    build_stack(setup)
    assert len(log) == 2


@pytest.mark.parametrize(("source", "message"), [
    ("class T:\n    duration = 1.0\n", "T is not a trajectory: it lacks sample"),
    ("class T:\n    duration = -1.0\n    def sample(self, t):\n"
     "        return ((0, 0, 0), (0, 0, 0), (0, 0, 0), 0.0, 0.0)\n", "duration must be"),
    ("class T:\n    duration = 5.0\n    def sample(self, t):\n        raise ValueError('no')\n",
     r"T.sample\(0.0\) fails: ValueError: no"),
    ("class T:\n    duration = 5.0\n    def sample(self, t):\n"
     "        return ((float('nan'), 0, 0), (0, 0, 0), (0, 0, 0), 0.0, 0.0)\n",
     "must be a Setpoint of finite numbers"),
])
def test_bad_trajectory_classes_are_refused(tmp_path: Path, source: str, message: str) -> None:
    plugin(tmp_path, source, "traj.py")
    with pytest.raises(ConfigError, match=f"--trajectory: .*{message}"):
        load_trajectory("traj.py:T", "--trajectory", tmp_path)


def test_a_trajectory_class_on_the_command_line_is_flown_from_the_start(
        tmp_path: Path) -> None:
    spec = f"{EXAMPLES / 'figure_eight.py'}:FigureEight"
    setup = load_setup(load_scenario(SCENARIO), trajectory=spec, quiet=True)
    stack = build_stack(setup)
    assert stack.trajectory is setup.trajectory and stack.commander.armed
    sample = setup.trajectory.sample(0.0)  # type: ignore[union-attr]
    assert sample.position == (0.0, 0.0, 0.0) and sample.velocity == (0.0, 0.0, 0.0)


def test_an_estimator_of_ones_own(tmp_path: Path) -> None:
    plugin(tmp_path, '''
        from autopilot.estimation.truth import TruthEstimator

        class Offset(TruthEstimator):
            name = "offset"
            reads_truth = True

            def __init__(self, home, gravity):
                super().__init__()
        ''', "est.py")
    spec = check_estimator("est.py:Offset", "--estimator", tmp_path)
    assert spec == f"{(tmp_path / 'est.py').resolve()}:Offset" and reads_truth(spec)
    assert make_estimator(spec, Home(0.0, 0.0, 0.0), 9.81).name == "offset"
    plugin(tmp_path, "class Half:\n    name = 'half'\n", "half.py")
    with pytest.raises(ConfigError, match="--estimator: Half is not an estimator: it lacks "
                                          "signal_names, status, signals, update"):
        check_estimator("half.py:Half", "--estimator", tmp_path)


def test_a_sweep_names_classes_from_its_own_folder() -> None:
    sweep = load_sweep(EXAMPLES / "se3_sweep.toml")
    assert {v.controller for v in sweep.variants} == {
        f"{(EXAMPLES / 'se3_controller.py').resolve()}:Se3Controller"}


def test_the_example_controller_satisfies_the_interface() -> None:
    """What the conformance kit checks, in brief: finite outputs within the rotor limits, an
    attitude reference within the tilt limit, reset() equal to fresh."""
    vehicle = load_vehicle(VEHICLE)
    kind = parse_controller(SE3)
    assert isinstance(kind, PluginController)
    fresh, used = kind.cls(vehicle), kind.cls(vehicle)
    for c in (fresh, used):
        c.tilt_max = math.radians(20.0)
    from autopilot.estimation.interface import VehicleEstimate
    from sitl_common.setpoints import hold
    far = VehicleEstimate(0, (5.0, -3.0, 1.0), (2.0, 0.0, -1.0), (0.96, 0.2, 0.1, 0.17),
                          (0.4, 0.2, 0.3), (1.0, -2.0, 0.5))
    sp = hold((0.0, 0.0, 2.0), 1.0)
    out = used.update(0.0, far, sp)
    assert all(0.0 <= w <= vehicle.max_rotor_speed for w in out.rotor_speeds)
    assert all(math.isfinite(s) for s in out.signals)
    assert len(out.signals) == len(kind.cls.signal_names)
    w, x, y, _ = used.attitude_reference()
    assert math.degrees(math.acos(1 - 2 * (x * x + y * y))) <= 20.0 + 1e-6
    used.reset()
    assert used.attitude_reference() == fresh.attitude_reference() == (1.0, 0.0, 0.0, 0.0)
    assert used.update(0.1, far, sp) == fresh.update(0.1, far, sp)


def test_in_one_process_classes_and_objects_go_where_names_go(tmp_path: Path) -> None:
    """load_setup takes a controller class and a setpoint source object, build_stack ready
    objects; the flight flies them (a short one, checked against the setpoint)."""
    from plant.build import build_plant
    from sitl.simulate import InProcessAutopilot, simulate

    se3 = load_class(SE3, "test")
    eight = load_class(f"{EXAMPLES / 'figure_eight.py'}:FigureEight", "test")
    scenario = load_scenario(FIGURE_EIGHT)
    setup = load_setup(scenario, controller=se3, trajectory=eight(), quiet=True)
    assert isinstance(setup.kind, PluginController) and setup.kind.cls is se3
    assert setup.gains_file == EXAMPLES / "se3_gains.toml"  # its family's file, by class
    mine = se3(setup.model, setup.gains)
    stack = build_stack(setup, controller=mine, estimator=TruthEstimator())
    assert stack.controller is mine and stack.trajectory is setup.trajectory
    plant = build_plant(scenario)
    simulate(plant, InProcessAutopilot(stack), duration=3.0)
    want = setup.trajectory.sample(stack.time)  # type: ignore[union-attr]
    got = plant.body.state.position
    assert math.dist(got, want.position) < 0.05, (got, want.position)
    with pytest.raises(ConfigError, match="--trajectory: int is not a trajectory"):
        load_setup(scenario, trajectory=3, quiet=True)  # type: ignore[arg-type]
