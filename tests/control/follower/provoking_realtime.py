"""The FR3's robot process as the reflex test runs it: the production loop
(:func:`gelloforce.control.follower.fr3_realtime.run`) with one thing added that only a
test does: on SIGUSR1, one torque step above the FCI's torque-rate limit, so that the
fault path is exercised by a real reflex of the (simulated) robot.

Started by path (``python provoking_realtime.py <settings json>``) from
``test_fr3_franka_sim.ProvokingFollower``; nothing of it ships in the package.
"""

from __future__ import annotations

import signal
import sys

import numpy as np

from gelloforce.control.follower import fr3_realtime as rt

#: 5 Nm in one 1 ms cycle is 5000 Nm/s, five times the FCI's torque-rate limit, which
#: the robot answers with a reflex (``controller_torque_discontinuity``).
PROVOKE_STEP_NM = 5.0


class ProvokingCycle(rt.ImpedanceCycle):
    """The production cycle; after SIGUSR1, its next torque has the step on joint 1."""

    pending = False

    def torque(
        self, target: np.ndarray, q: np.ndarray, dq: np.ndarray, coriolis: np.ndarray, dt_s: float
    ) -> np.ndarray:
        tau = super().torque(target, q, dq, coriolis, dt_s)
        if ProvokingCycle.pending:
            ProvokingCycle.pending = False
            tau = tau.copy()
            tau[0] += PROVOKE_STEP_NM
        return tau


def _on_signal(signum: int, frame: object) -> None:
    ProvokingCycle.pending = True


if __name__ == "__main__":
    signal.signal(signal.SIGUSR1, _on_signal)
    rt.run(rt.RealtimeSettings.from_json(sys.argv[1]), cycle=ProvokingCycle)
