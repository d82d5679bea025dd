"""MDP solving on an environment's exact model: the transition-model interface
(:mod:`.model`), its product with an LTL monitor (:mod:`.product`) and optimal and
optimal-safe policies on that product (:mod:`.solve`).

It sits above ``train`` and below ``verify``: it solves models, it does not verify runs.
Importing it registers the model-based shield's table builder (:mod:`.shield_table`) with
the safety layer, which cannot import this package.
"""

from ltlsafe.mdp import shield_table as shield_table
