"""Building DTMCs to verify: from recorded trajectories under an abstraction
(:mod:`.abstraction`, :mod:`.from_trajectories`) and, where the environment has an exact
model, the chain a policy induces on it (:mod:`.induced`).
"""
