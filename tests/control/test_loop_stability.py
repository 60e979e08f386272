"""k_f at the documented safe maximum is stable; far above it the passivity guard
keeps the feedback port from generating energy, which it does without the guard."""

import numpy as np
import pytest

from gelloforce.control.loop import K_F_SAFE_MAX, LoopConfig

from .conftest import make_loop, press_target


def _press(rig, k_f: float, guard: bool):
    rig.reset(0)
    loop = make_loop(rig, controller="fp", k_f=k_f, k_f_max=1.0, passivity_guard=guard)
    for _ in range(25):
        loop.tick()
    loop.engage()
    for _ in range(60):
        loop.tick()
    rig.set_hand_target(press_target(rig), 0.0)
    samples = [loop.tick() for _ in range(150)]
    tau_l = np.array([s.tau_leader for s in samples])
    dq_l = np.array([s.dq_leader for s in samples])
    # What a passivity observer measures: energy the feedback torque put into the leader.
    energy_j = np.cumsum((tau_l * dq_l).sum(axis=1) / 50.0)
    return samples, tau_l, dq_l, energy_j, loop


def test_safe_maximum_gives_steady_bounded_contact(rig):
    samples, tau_l, dq_l, energy, _ = _press(rig, K_F_SAFE_MAX, guard=False)
    last = slice(-50, None)
    true = np.array([s.tau_ext_true for s in samples])
    assert np.all(np.abs(true[last, 3]) > 1.0)  # never loses contact
    assert tau_l[last].std(axis=0).max() < 0.02  # no chatter
    assert np.sqrt((dq_l[last] ** 2).mean()) < 0.02
    assert abs(energy[-1] - energy[-50]) < 0.01  # no energy generated at steady state


def test_well_above_the_maximum_the_guard_prevents_energy_growth(rig):
    k_f = 5 * K_F_SAFE_MAX
    _, tau_l_free, _, energy_free, _ = _press(rig, k_f, guard=False)
    # Without the guard the loop chatters and keeps generating energy, second after second.
    assert energy_free[49] > 0.1
    assert energy_free[-1] > 2.0 * energy_free[49]
    _, tau_l, _, energy, loop = _press(rig, k_f, guard=True)
    # With it, the feedback port stays passive: generated energy is bounded near zero...
    assert energy.max() < 0.25 * energy_free[-1]
    assert energy[-1] <= 0.02
    assert loop.guard.dissipated_j > 0
    # ...and the leader torque never leaves the servo-derived saturation.
    assert np.all(np.abs(tau_l) <= loop.conditioner.saturation_nm + 1e-9)


def test_k_f_above_safe_maximum_needs_the_guard():
    with pytest.raises(ValueError, match="outside the range the rig allows"):
        LoopConfig(k_f=2.0)
    from gelloforce.control.loop import TeleopLoop

    class _Dummy:
        def max_torque_nm(self):
            return np.full(7, 0.4)

    loop = TeleopLoop(_Dummy(), object(), LoopConfig(passivity_guard=False))
    with pytest.raises(ValueError, match="passivity guard is off"):
        loop.set_kf(K_F_SAFE_MAX * 2)
    loop.set_kf(K_F_SAFE_MAX)
