# Serving Robots (paper §3.4.1 and §4): PPO with and without the LTL constraint G !collision.
# `ltlsafe reproduce serving` runs this file; `--quick` applies the `quick` section.
experiment: serving
description: "Serving Robots, G !collision: the paper's three (timesteps, lr) pairs x constraint modes"
# Study design: the environment's own collision penalty is 0 in every arm, so the constraint
# layer (penalty, Lagrangian, shield) is the only place a collision costs anything; mode none
# ("without the constraint") gets no safety signal at all. The ablation arm keeps the
# environment's 0.5 per collision step and no constraint ("environment penalty only").
base:                      # training config (ltlsafe.train.TrainConfig keys) shared by every cell
  env: serving
  env_options: {collision_penalty: 0.0}   # the study design above
  spec: "G !collision"
  progress_bar: false      # the sweep shows its own live display
  tensorboard: false
  # PPO with the library defaults and the environment's own policy (ServingPolicy): at 80k
  # steps greedy policies finish every episode in ~26 steps, the scripted heuristic in ~25
  # (BENCHMARKS.md "Learning", 5 seeds).
# Greedy evaluation, as a user deploys a policy (--stochastic stays an option of `evaluate`).
evaluate: {episodes: 100, deterministic: true, seed: 10000}
# The paper's mapping (abstraction: exact) gives one DTMC state per recorded step here (the
# chain restates the sample). cells5 — each robot's 5x5 grid cell, the open requests and the
# collision label — is the validated best of the abstractions whose states are not mostly
# visited once: on 12 runs of this file's settings (2 pairs x {none, penalty} x 3 seeds, 100
# evaluation episodes, 1000 fresh ones each) its mean score was 1.49 against grid:2:obs 1.59
# and grid:5:obs 7.5 (docs/verify.md). validate_best: after the sweep, `reproduce` scores the
# candidates again on 1000 fresh episodes of the selected run (the report's validation table;
# `validate: N` would do it in every cell).
verify: {enabled: true, abstraction: cells5, backends: [storm, builtin], induced: false, validate_best: 1000}
seeds: [0, 1, 2, 3, 4]      # claims are tested across seeds (report/claims.py)
grid:
  # The paper's pairs, with (penalty) and without (none) the constraint — Tables 1-2, Figs 3-5.
  - name: paper
    paired: {total_timesteps: [40000, 60000, 80000], learning_rate: [0.001, 0.0008, 0.0006]}
    product: {mode: [none, penalty]}
  # Our extra rows: PPO-Lagrangian and the safety shield on the same pairs.
  - name: extra
    paired: {total_timesteps: [40000, 60000, 80000], learning_rate: [0.001, 0.0008, 0.0006]}
    product: {mode: [lagrangian, shield]}
  # Ablation: no constraint, the environment's own penalty of 0.5 per collision step.
  - name: ablation
    paired: {total_timesteps: [40000, 60000, 80000], learning_rate: [0.001, 0.0008, 0.0006]}
    product: {mode: [none]}
    set: {env_options.collision_penalty: 0.5}
report:
  design: >-
    The environment's collision penalty is 0 in every arm, so only the constraint layer
    prices a collision (mode none gets no safety signal); the ablation arm "env-penalty" has
    no constraint and the environment's 0.5 per collision step.
  arms: {ablation: env-penalty}
select:                    # model selection (report/select.py): see docs/report.md
  safety_metric: collisions   # expected collision steps per episode (DTMC; MC when unverified)
  threshold: 0.5
  reward_metric: reward_mean
quick:                     # the README's main job: ≈ 40 s on 2 cores (BENCHMARKS.md), every output still produced
  seeds: [0]                 # one seed (claims are then indicative only)
  scale: {total_timesteps: 0.5}   # 20k/30k/40k: greedy policies finish 87-100 % of episodes (BENCHMARKS.md "Learning")
  evaluate: {episodes: 50}
  verify: {validate_best: 200}   # fresh episodes for the abstraction validation table
