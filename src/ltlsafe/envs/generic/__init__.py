"""Any Gymnasium environment as a batched core with a profile (``env: gym:ID`` in a config).

* :mod:`~ltlsafe.envs.generic.hooks` — the ``module:function`` hooks (labelling), loaded
  and checked with one-line errors;
* :mod:`~ltlsafe.envs.generic.single` — one copy: ``gymnasium.make``, the config's
  wrappers, labels in ``info``, the shield's prediction (own method, clone/restore or
  deepcopy), the flattened observation;
* :mod:`~ltlsafe.envs.generic.core` — :class:`GymCore`, ``N`` copies behind SB3's
  ``DummyVecEnv``/``SubprocVecEnv`` speaking the core contract;
* :mod:`~ltlsafe.envs.generic.profile` — the profile built on first use.

docs/own_env.md walks through it with MiniGrid and highway-env.
"""
