"""Acting: a policy in the environment a run trains and is evaluated in.

Below ``train`` and ``verify``, which both run policies:

* :mod:`.venv` — the config's batched core behind its constraint layer, as an SB3 VecEnv
  (:func:`~ltlsafe.rollout.venv.build_venv`), and seeding;
* :mod:`.vec_env` — that VecEnv (:class:`~ltlsafe.rollout.vec_env.ConstrainedVecEnv`), with
  :mod:`.shaping` (potential-based reward shaping);
* :mod:`.actors` — the policies that act (a run's model, random, reference policies) and the
  shield's tie-break rule;
* :mod:`.episodes` — one episode per copy, recorded as trajectory rows;
* :mod:`.model_io` — the one place models are loaded;
* :mod:`.cost_critic` — SAC and TD3 with a cost critic, the off-policy Lagrangian's learners
  (here, below ``train``, because loading a run's model must know their classes);
* :mod:`.sb3_hooks` — the policy's action probabilities (the shield's tie-break);
* :mod:`.facts` — what verification reads from a run folder (:class:`~ltlsafe.rollout.facts.RunFacts`).

Nothing here is imported by ``import ltlsafe.rollout`` (SB3 and torch load only when used).
"""
