"""The soft-hand grasp against known answers: energy balance of the law, static deflection
K⁻¹w in PyBullet, slip above the limit and not below."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from framework.core.config.schema import SoftHandGraspConfig
from sim._pybullet import p
from sim.grasp import CouplingGains, FrameMotion, SoftHandGrasp, coupling_wrench
from sim.world import _Client

HANDLE = np.array([0.0, 0.3, 0.09])  # the handle point in the free body's frame [m]


def _smooth(rng: np.random.Generator, amplitude: float):
    """A random smooth signal (3,) of time: a sum of three sines per axis, and its derivative."""
    a = rng.uniform(-amplitude, amplitude, (3, 3))
    w = rng.uniform(1.0, 12.0, (3, 3))
    phase = rng.uniform(0.0, 2 * np.pi, (3, 3))

    def value(t):
        return (a * np.sin(w * t + phase)).sum(axis=1)

    def rate(t):
        return (a * w * np.cos(w * t + phase)).sum(axis=1)

    return value, rate


def _frame(rng: np.random.Generator, offset: np.ndarray, amplitude: float, angle: float):
    """A rigid frame moving randomly: FrameMotion at time t, its velocity that of its origin."""
    x, dx = _smooth(rng, amplitude)
    phi, dphi = _smooth(rng, angle)

    def motion(t):
        R = pin.exp3(phi(t))
        omega = R @ pin.Jexp3(phi(t)) @ dphi(t)  # world angular velocity of R = exp(φ)
        return FrameMotion(offset + x(t), R, dx(t), omega)

    return motion


@settings(max_examples=8, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1), log_gains=st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4)
)
def test_coupling_conserves_energy_and_only_dissipates(seed, log_gains):
    """∫ (power the bodies put in) dt = ΔU + ∫ dissipation, over a random excitation of both
    frames (anisotropic gains), to 1e-4 of the work's scale; the dissipation is never negative."""
    rng = np.random.default_rng(seed)
    scale = 10.0 ** np.array(log_gains)
    gains = CouplingGains(
        stiffness=3000.0 * scale[0] * rng.uniform(0.3, 1.0, 3),
        rotational_stiffness=10.0 * scale[1] * rng.uniform(0.3, 1.0, 3),
        damping=20.0 * scale[2] * rng.uniform(0.3, 1.0, 3),
        rotational_damping=0.05 * scale[3] * rng.uniform(0.3, 1.0, 3),
    )
    hand = _frame(rng, np.zeros(3), 0.01, 0.3)
    handle = _frame(rng, np.zeros(3), 0.01, 0.3)
    dt, n = 5e-5, 20_000  # 1 s
    power = np.empty(n + 1)
    dissipation = np.empty(n + 1)
    energy = []
    for i in range(n + 1):
        t = i * dt
        g, s = hand(t), handle(t)
        # the hand body's velocity at the handle point: v_G + ω_G × (x_S − x_G)
        g_at_s = g._replace(
            velocity=g.velocity + np.cross(g.angular_velocity, s.position - g.position)
        )
        w = coupling_wrench(g_at_s, s, gains)
        # power into the coupling = −(power it delivers to the saw and to the hand)
        power[i] = -(
            w.force @ (s.velocity - g_at_s.velocity)
            + w.moment @ (s.angular_velocity - g.angular_velocity)
        )
        dissipation[i] = w.dissipation
        if i in (0, n):
            energy.append(w.energy)
    assert dissipation.min() >= 0.0
    work = np.trapezoid(power, dx=dt)
    lost = np.trapezoid(dissipation, dx=dt)
    scale_j = np.trapezoid(np.abs(power), dx=dt) + abs(energy[1]) + abs(energy[0])
    assert abs(work - (energy[1] - energy[0] + lost)) <= 1e-4 * scale_j


class _Bench:
    """PyBullet, no gravity: a fixed "hand" box holding a free 1 kg body through the soft grasp."""

    def __init__(self, config: SoftHandGraspConfig, hand_rotation: np.ndarray):
        self.client = p.connect(p.DIRECT)
        pb = self.pb = _Client(self.client)
        pb.setGravity(0, 0, 0)
        pb.setTimeStep(1e-3)
        box = pb.createCollisionShape(p.GEOM_BOX, halfExtents=[0.01, 0.3, 0.04])
        self.body = pb.createMultiBody(1.0, box, -1, [0.1, 0.2, 0.5], [0, 0, 0, 1])
        handle_world = np.array([0.1, 0.2, 0.5]) + HANDLE
        q = pin.Quaternion(hand_rotation)
        small = pb.createCollisionShape(p.GEOM_SPHERE, radius=0.01)
        self.hand = pb.createMultiBody(0.0, small, -1, handle_world.tolist(), [q.x, q.y, q.z, q.w])
        pb.setCollisionFilterPair(self.hand, self.body, -1, -1, 0)
        handles = {"A": pin.SE3(np.eye(3), HANDLE)}
        self.grasp = SoftHandGrasp(pb, {"A": (self.hand, -1)}, self.body, handles, config)

    def hold(self, force: np.ndarray, moment: np.ndarray, steps: int, ramp: int = 1) -> None:
        """Push the free body with (force at the handle point, moment) for ``steps`` steps, the
        load rising linearly over the first ``ramp`` steps (a quasi-static load: no overshoot)."""
        pb = self.pb
        for k in range(steps):
            load = min(1.0, (k + 1) / ramp)
            position, quat = pb.getBasePositionAndOrientation(self.body)
            R = np.array(pb.getMatrixFromQuaternion(quat)).reshape(3, 3)
            at = (np.array(position) + R @ HANDLE).tolist()
            pb.applyExternalForce(self.body, -1, (load * force).tolist(), at, p.WORLD_FRAME)
            pb.applyExternalTorque(self.body, -1, (load * moment).tolist(), p.WORLD_FRAME)
            self.grasp.before_step()
            pb.stepSimulation()

    def close(self) -> None:
        p.disconnect(self.client)


GAINS = {
    "stiffness": (2000.0, 3500.0, 5000.0),
    "rotational_stiffness": (8.0, 12.0, 20.0),
    "damping": (30.0, 30.0, 30.0),
    "rotational_damping": (0.4, 0.4, 0.4),
}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_static_deflection_is_the_compliance_times_the_wrench(seed):
    """Under a constant wrench w the settled deflection is K⁻¹w (translation and rotation, 2 %),
    whatever the hand's orientation (the gains act along the handle frame's axes)."""
    rng = np.random.default_rng(seed)
    hand_rotation = pin.exp3(rng.normal(size=3))
    bench = _Bench(SoftHandGraspConfig(**GAINS, max_force=1e3, max_moment=1e3), hand_rotation)
    try:
        force = rng.uniform(5.0, 15.0, 3) * rng.choice([-1, 1], 3)
        moment = rng.uniform(0.1, 0.3, 3) * rng.choice([-1, 1], 3)
        bench.hold(force, moment, 4000)
        deflection, rotation = bench.grasp.deflection("A")
        # p is in G's axes: the free body's at the start (W's), G being fixed to the fixed hand;
        # θ balances the moment in the handle frame's axes, which turned with the body
        _, quat = bench.pb.getBasePositionAndOrientation(bench.body)
        R_s = np.array(bench.pb.getMatrixFromQuaternion(quat)).reshape(3, 3)
        expected_p = force / np.array(GAINS["stiffness"])
        expected_theta = (R_s.T @ moment) / np.array(GAINS["rotational_stiffness"])
        np.testing.assert_allclose(
            deflection, expected_p, rtol=0.02, atol=0.02 * np.abs(expected_p).max()
        )
        np.testing.assert_allclose(
            rotation, expected_theta, rtol=0.02, atol=0.02 * np.abs(expected_theta).max()
        )
        assert bench.grasp.slips["A"].ticks == 0
    finally:
        bench.close()


@pytest.mark.parametrize(("factor", "slips"), [(0.8, False), (1.5, True)])
def test_grasp_slips_above_its_force_limit_and_not_below(factor, slips):
    config = SoftHandGraspConfig(**GAINS, max_force=20.0, max_moment=1e3)
    bench = _Bench(config, np.eye(3))
    try:
        bench.hold(np.array([0.0, factor * 20.0, 0.0]), np.zeros(3), 2500, ramp=1000)
        record = bench.grasp.slips["A"]
        assert (record.ticks > 0) is slips
        deflection, _ = bench.grasp.deflection("A")
        if slips:  # the spring stays at its limit while the body slides away
            force = np.linalg.norm(np.array(GAINS["stiffness"]) * deflection)
            assert force == pytest.approx(20.0, rel=1e-6)
            assert record.distance > 0.05
        else:
            assert record.distance == 0.0
            assert deflection[1] == pytest.approx(0.8 * 20.0 / GAINS["stiffness"][1], rel=0.02)
    finally:
        bench.close()


@pytest.mark.parametrize(("factor", "slips"), [(0.8, False), (1.5, True)])
def test_grasp_rotates_above_its_moment_limit_and_not_below(factor, slips):
    config = SoftHandGraspConfig(**GAINS, max_force=1e3, max_moment=0.5)
    bench = _Bench(config, np.eye(3))
    try:
        bench.hold(np.zeros(3), np.array([factor * 0.5, 0.0, 0.0]), 2500, ramp=1000)
        record = bench.grasp.slips["A"]
        assert (record.ticks > 0) is slips
        assert (record.angle > 0.1) is slips
    finally:
        bench.close()
