"""Fresh episodes of a run's policy (:mod:`.fresh`) and what is measured on them:
statistical model checking with a guarantee (:mod:`.smc`) and abstractions validated against
the episodes (:mod:`.validation`).
"""
