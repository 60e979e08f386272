"""Where a simulated rollout's targets go (``evaluate(rollout_mode=...)``), as a name list
light enough for the experiment's config and the CLI to import without the loop.

``leader``: the policy replaces the leader (:mod:`learning.sim_rollout`, the paper's
deployment); ``operator_hand``: it moves the simulated operator's hand on the virtual
GELLO, FP feedback on (:mod:`learning.evaluate`).
"""

ROLLOUT_MODES = ("leader", "operator_hand")

#: Rollouts per evaluated policy (the paper's 15 per training seed) and a rollout's
#: time limit in simulated seconds: the defaults of ``evaluate``, ``gelloforce eval``,
#: the web's evaluation form and the experiment.
DEFAULT_ROLLOUTS = 15
DEFAULT_ROLLOUT_SECONDS = 25.0

#: Rollouts run side by side in one process in ``leader`` mode, their policy queries
#: batched (:func:`learning.sim_rollout.run_leader_rollouts`): the experiment's and
#: ``gelloforce eval``'s default. Chosen by ``benchmarks/experiment_speed.py`` (rollout rows,
#: docs/benchmarks.md).
DEFAULT_ROLLOUT_BATCH = 4
