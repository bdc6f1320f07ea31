"""Third-party plugins, installed as distributions through entry points, in real episodes.

The controller below is written from the README's contract alone (``framework.core.controller``,
Pinocchio), as a user would: a plain Jᵀ Cartesian impedance with gravity compensation. The
misbehaving plugins each end in the documented fault or in counted safety interventions —
never in a traceback — and the torques that reach the joints never break a limit.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from framework.core.config import load_config
from framework.core.registry import CONTROLLERS, STIFFNESS_SOURCES
from sim.episode import simulate
from sim.episode_log import nonfinite_values
from sim.measured import stroke_means
from tests.plugin_distribution import write_distribution

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
SHORT = ["task.strokes=3", "duration=10.0"]

pytestmark = pytest.mark.slow

PLUGIN_MODULE = textwrap.dedent(
    '''\
    import numpy as np
    import pinocchio as pin
    import pydantic

    from framework.core.controller import Controller, ControllerDiagnostics
    from framework.core.stiffness_source import StiffnessSource


    class JtParams(pydantic.BaseModel):
        model_config = pydantic.ConfigDict(extra="forbid")
        rotational_stiffness: float = 30.0  # [N·m/rad]
        mass: float = 3.0  # [kg] assumed apparent mass for the damping 2√(k m)
        joint_damping: float = 1.0  # [N·m·s/rad]
        mode: str = "good"  # good | silent | claims-lead | nan | huge | raise | late-raise


    class JtImpedance(Controller):
        """τ = Jᵀ [K e + D ė + f_ff; K_r e_R − D_r ω] + g(q) − d q̇ (no null-space control)."""

        Params = JtParams

        def reset(self, state):
            self.data = self.robot.model.createData()
            self.frame = self.robot.model.getFrameId("panda_hand_tcp")
            self.last_force = None

        def compute(self, state, reference, stiffness):
            p, model, data = self.params, self.robot.model, self.data
            if p.mode == "raise" or (p.mode == "late-raise" and state.t > 3.0):
                raise RuntimeError("deliberate failure")
            J = pin.computeFrameJacobian(model, data, state.q, self.frame,
                                         pin.LOCAL_WORLD_ALIGNED)
            oMf = data.oMf[self.frame]
            v = J @ state.dq
            e = reference.position - oMf.translation
            de = reference.linear_velocity - v[:3]
            D = 2.0 * np.sqrt(np.maximum(np.diag(stiffness), 0.0) * p.mass)
            force = stiffness @ e + D * de
            e_r = pin.log3(reference.rotation @ oMf.rotation.T)
            moment = p.rotational_stiffness * e_r - 2.0 * np.sqrt(p.rotational_stiffness * 0.1) * v[3:]
            wrench = np.concatenate([force, moment]) + reference.wrench
            tau = J.T @ wrench + pin.computeGeneralizedGravity(model, data, state.q)
            tau -= p.joint_damping * state.dq
            self.last_force = force
            if p.mode == "nan" and state.t > 3.0:
                tau[2] = np.nan
            if p.mode == "huge":
                tau = 10.0 * self.robot.tau_max * np.sign(tau)
            return tau

        def diagnostics(self):
            if self.params.mode == "silent":
                return None
            if self.params.mode == "claims-lead" and self.robot.model.jointPlacements[1].translation[1] < 0:
                return ControllerDiagnostics(reactive_force=5.0 * self.last_force)  # robot A boasts
            return ControllerDiagnostics(reactive_force=self.last_force)


    class BadParams(pydantic.BaseModel):
        model_config = pydantic.ConfigDict(extra="forbid")
        mode: str = "indefinite"  # indefinite | asymmetric | nan


    class BadStiffness(StiffnessSource):
        Params = BadParams

        def stiffness(self, position, t):
            if self.params.mode == "indefinite":
                return np.diag([-50.0, 800.0, 800.0])
            if self.params.mode == "asymmetric":
                K = np.diag([0.0, 800.0, 800.0])
                K[1, 2] = 100.0
                return K
            return np.full((3, 3), np.nan) if t > 3.0 else np.diag([0.0, 800.0, 800.0])
    '''
)


@pytest.fixture(scope="module")
def plugins(tmp_path_factory):
    """Install the module above as the distribution ``stiffcast-thirdparty`` (entry points)."""
    root = tmp_path_factory.mktemp("site")
    write_distribution(
        root,
        "stiffcast-thirdparty",
        {
            "stiffcast.controllers": {"jt-impedance": "stiffcast_thirdparty:JtImpedance"},
            "stiffcast.stiffness_sources": {"bad": "stiffcast_thirdparty:BadStiffness"},
        },
        {"stiffcast_thirdparty": PLUGIN_MODULE},
    )
    sys.path.insert(0, str(root))
    CONTROLLERS.refresh()
    STIFFNESS_SOURCES.refresh()
    yield root
    sys.path.remove(str(root))
    sys.modules.pop("stiffcast_thirdparty", None)
    CONTROLLERS.refresh()
    STIFFNESS_SOURCES.refresh()


def run(*overrides: str):
    return simulate(load_config(CONFIGS / "e2_constant_y.yaml", [*SHORT, *overrides]))


def jt(mode: str = "good") -> str:
    return f"controller={{plugin: jt-impedance, params: {{mode: {mode}}}}}"


def assert_no_violations(m):
    assert m["torque_limit_violations"] == 0
    assert m["torque_rate_violations"] == 0


def test_third_party_controller_saws_through_the_contract(plugins):
    log, m = run(jt())
    assert_no_violations(m)
    assert m["stable"] and m["completed"] and m["fault"] is None
    assert m["strokes"] == 3
    for r in ("A", "B"):
        assert m["robots"][r]["max_abs_error_m"]["y"] < 0.05
        assert m["robots"][r]["max_abs_error_m"]["z"] < 0.03
    # what the framework measures is always there; what the contract reports is logged beside
    # it, and what it does not report is NaN
    assert np.isfinite(log["A_reactive_force"]).all()
    assert np.isfinite(log["A_reactive_force_reported"]).all()
    assert np.isnan(log["A_tank_level"]).all() and np.isnan(log["A_stiffness_reported"]).all()
    # the force its torque exerts at the TCP is what its hand puts on the saw, stroke by stroke;
    # what it reports is its law's K e + D ė, without its joint damping −d q̇ (≈ 2.5 N of it
    # along y here): the framework shows the report and flags the difference
    for r in ("A", "B"):
        measured = stroke_means(log, f"{r}_reactive_force", (1,))
        on_saw = stroke_means(log, f"{r}_grasp_force", (1,))
        np.testing.assert_allclose(measured, on_saw, rtol=0.05)
        reported = stroke_means(log, f"{r}_reactive_force_reported", (1,))
        assert all(rep > 1.2 * mea for rep, mea in zip(reported, measured, strict=True))
    assert not m["diagnostics_agree"] and "reported" in m["diagnostics_disagreements"]["A"][0]


def learned(*overrides: str):
    return simulate(load_config(CONFIGS / "e2_learned_y.yaml", [*SHORT, *overrides]))


def test_roles_are_measured_whatever_a_controller_reports(plugins):
    """A controller that reports nothing, and one whose robot A claims five times its force,
    get the roles the measured forces give: the hands' forces on the saw, and the force their
    torques exert at the TCP. The claim is shown, and flagged."""
    undamped = "controller.params.joint_damping=0.0"  # its law's force then near its torque's
    _, silent = learned(jt("silent"), undamped)
    assert silent["stable"] and silent["completed"]
    assert silent["leaders"] == silent["leaders_hand_force"]
    assert silent["puller_led_fraction"] >= 0.6  # learned K_y: the puller leads
    assert silent["leaders_reported"] is None and silent["diagnostics_agree"]
    assert all(
        v is not None for r in "AB" for v in silent["robots"][r]["mean_abs_force_n"].values()
    )
    _, boast = learned(jt("claims-lead"), undamped)
    assert boast["leaders"] == silent["leaders"]
    assert boast["leaders_reported"] == ["A"] * len(boast["leaders"])
    assert not boast["diagnostics_agree"]
    flagged = boast["diagnostics_disagreements"]
    assert len(flagged["A"]) == len(boast["leaders"])  # every stroke of A's claim is flagged
    reported = boast["robots"]["A"]["stroke_mean_abs_force_y_n"]
    assert all(
        f"measured {f:.4g} N" in line for f, line in zip(reported, flagged["A"], strict=True)
    )


def test_non_finite_torque_is_a_plugin_fault_and_a_safe_stop(plugins):
    log, m = run(jt("nan"))
    assert m["fault_kind"] == "plugin" and not m["completed"]
    assert "'jt-impedance'" in m["fault"] and "non-finite torque" in m["fault"]
    assert m["safety"]["nonfinite_ticks"] >= 1 and m["safety"]["safe_stop_ticks"] > 0
    assert_no_violations(m)
    assert np.isfinite(log["A_tau"]).all() and np.isfinite(log["B_tau"]).all()
    assert log["t"][-1] < 3.0 + 0.6  # stopped shortly after the fault
    assert log["A_safety_stop"][-1] == 1.0


def test_ten_times_the_torque_limits_is_saturated_and_counted(plugins):
    _, m = run(jt("huge"), "duration=2.0")
    assert m["safety"]["saturated_ticks"] > 1000
    assert m["safety"]["rate_limited_ticks"] > 1000
    assert_no_violations(m)


@pytest.mark.parametrize("mode", ["raise", "late-raise"])
def test_a_controller_that_raises_is_a_fault_not_a_crash(plugins, mode):
    log, m = run(jt(mode))
    assert m["fault_kind"] == "plugin"
    assert "'jt-impedance' raised RuntimeError: deliberate failure" in m["fault"]
    assert_no_violations(m)
    assert np.isfinite(log["A_tau"]).all()


@pytest.mark.parametrize("mode", ["indefinite", "asymmetric"])
def test_a_non_spd_stiffness_is_projected_and_counted(plugins, mode):
    log, m = run("stiffness.A={plugin: bad, params: {mode: " + mode + "}}", "duration=3.0")
    assert m["safety"]["robots"]["A"]["stiffness_projected_ticks"] == 3000
    assert m["safety"]["robots"]["B"]["stiffness_projected_ticks"] == 0
    applied = log["A_stiffness_commanded"]  # what the framework passed on, after the projection
    assert np.all(np.linalg.eigvalsh(applied) >= -1e-9)  # what acted was SPD
    np.testing.assert_allclose(applied, np.swapaxes(applied, 1, 2), atol=1e-9)
    assert_no_violations(m)


def test_a_nan_stiffness_is_a_plugin_fault(plugins):
    _, m = run("stiffness.B={plugin: bad, params: {mode: nan}}")
    assert m["fault_kind"] == "plugin" and "robot B" in m["fault"] and "'bad'" in m["fault"]
    assert_no_violations(m)


def test_a_dropped_first_tick_completes():
    """The seed of issue #11 whose first control tick was dropped used to crash."""
    log, m = run("disturbances.dropped_tick_probability=0.05", "seed=34")
    assert log["A_dropped"][0] == 1.0 or log["B_dropped"][0] == 1.0
    assert m["completed"] and m["stable"]
    assert_no_violations(m)
    # before the first command the log holds the documented defaults, never NaN
    assert nonfinite_values(log) == 0
    first = "A" if log["A_dropped"][0] else "B"
    np.testing.assert_array_equal(log[f"{first}_stiffness_commanded"][0], np.zeros((3, 3)))


def test_an_engage_timeout_is_not_a_completed_run():
    _, m = run("task.engage_timeout=0.05")
    assert not m["completed"]
    assert not m["stable"]  # nothing was sawn: no evidence of stability, and the fault says why
    assert m["fault_kind"] == "task" and "engage timeout" in m["fault"]
    assert m["strokes"] == 0


def test_the_cli_reports_a_plugin_fault_in_one_line_and_keeps_the_run(plugins, tmp_path):
    env = {**os.environ, "PYTHONPATH": f"{plugins}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    env.pop("STIFFCAST_DEBUG", None)
    cmd = [
        sys.executable,
        "-m",
        "framework",
        "run",
        str(CONFIGS / "e2_constant_y.yaml"),
        "--set",
        jt("raise"),
        "--set",
        "outputs.figures=false",
        "--root",
        str(tmp_path),
        "-q",
    ]
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 1
    assert "Traceback" not in out.stderr
    errors = [line for line in out.stderr.splitlines() if line.startswith("stiffcast: error")]
    assert len(errors) == 1 and "'jt-impedance' raised RuntimeError" in errors[0]
    (run,) = tmp_path.iterdir()
    assert (run / "metrics.json").is_file() and (run / "log.npz").is_file()


def readme_block(marker: str) -> str:
    """The README's python block that starts with the comment line ``marker``."""
    text = (CONFIGS.parent / "README.md").read_text(encoding="utf-8")
    start = text.index(f"```python\n{marker}\n") + len("```python\n")
    return text[start : text.index("```", start)]


def install_readme_plugins(tmp_path: Path, monkeypatch, controller: str = "readme-jt") -> None:
    """The README's two plugin modules, copied verbatim, as an installed distribution (the
    controller under the name ``controller``, the source as ``ramp``)."""
    write_distribution(
        tmp_path,
        "readme-plugin",
        {
            "stiffcast.controllers": {controller: "readme_controllers:JtImpedance"},
            "stiffcast.stiffness_sources": {"ramp": "readme_sources:RampStiffness"},
        },
        {
            "readme_controllers": readme_block("# mypkg/controllers.py"),
            "readme_sources": readme_block("# mypkg/sources.py"),
        },
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    CONTROLLERS.refresh()
    STIFFNESS_SOURCES.refresh()


def forget_readme_plugins() -> None:
    for module in ("readme_controllers", "readme_sources"):
        sys.modules.pop(module, None)
    CONTROLLERS.refresh()
    STIFFNESS_SOURCES.refresh()


def test_the_readme_controller_saws_as_written(tmp_path, monkeypatch):
    """The Jᵀ controller of the README's plugin section, copied verbatim, in a real episode."""
    install_readme_plugins(tmp_path, monkeypatch)
    try:
        log, m = run(
            "controller={plugin: readme-jt, params: {mass: 2.5}}",
            "stiffness.B={plugin: ramp, params: {k0: 600, slope: 20}}",
        )
    finally:
        forget_readme_plugins()
    assert_no_violations(m)
    assert m["stable"] and m["completed"] and m["strokes"] == 3
    for r in ("A", "B"):
        assert m["robots"][r]["max_abs_error_m"]["z"] < 0.03
    np.testing.assert_allclose(
        log["B_stiffness_commanded"][-1], (600 + 20 * log["t"][-1]) * np.eye(3)
    )
