"""Learning: episode storage, ACT with force inputs, training and the deployable policy.

Heavy imports (torch) are not done here, so ``import episode`` stays cheap for
the recorder; import ``learning.policy`` / ``learning.train`` where they are needed.
"""
