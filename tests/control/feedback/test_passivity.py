"""The passivity observer/controller removes generated energy and leaves passive flow alone."""

import numpy as np

from gelloforce.control.feedback.passivity import PassivityGuard


def test_passive_spring_is_untouched():
    guard = PassivityGuard()
    dt = 0.002
    for k in range(1000):
        q = 0.1 * np.sin(2 * np.pi * k * dt)
        dq = 0.2 * np.pi * np.cos(2 * np.pi * k * dt)
        tau = np.array([-5.0 * q])  # a spring: stores and returns energy, never generates
        out = guard.apply(tau, np.array([dq]), dt)
    # Semi-discrete integration leaves tiny numerical surplus; nothing material is damped.
    assert guard.dissipated_j < 1e-3
    assert np.allclose(out, tau, atol=1e-2)


def test_active_torque_is_damped_to_keep_energy_non_positive():
    guard = PassivityGuard(max_damping_nms=100.0)
    dt = 0.002
    dq = np.array([1.0])
    for _ in range(100):
        out = guard.apply(np.array([0.5]), dq, dt)  # pushes along the motion: energy source
        assert guard.energy_j <= 1e-12
    assert out[0] <= 1e-9
    assert guard.dissipated_j > 0.09  # ≈ 0.5 Nm * 1 rad/s * 0.2 s generated, then removed
