"""Building DTMCs to verify: from recorded trajectories under an abstraction
(:mod:`.abstraction`, :mod:`.from_trajectories`) and, where the environment has an exact
model, the chain a policy induces on it (:mod:`.induced`), or on the product of the model
with the spec's monitor when the policy depends on it — a shield, product observations
(:mod:`.product_chain`); :mod:`.run_chain` picks the one a run needs.
"""
