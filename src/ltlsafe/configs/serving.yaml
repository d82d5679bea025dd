# Serving Robots (paper §3.4.1 and §4): PPO with and without the LTL constraint G !collision.
# `ltlsafe reproduce serving` runs this file; `--quick` applies the `quick` section.
experiment: serving
description: "Serving Robots, G !collision: the paper's three (timesteps, lr) pairs x constraint modes"
base:                      # training config (ltlsafe.train.TrainConfig keys) shared by every cell
  env: serving
  spec: "G !collision"
  progress_bar: false      # the sweep shows its own live display
  tensorboard: false
  # Learning-first PPO settings for this sweep (ltlsafe's defaults favour throughput): 78 updates
  # of 10 epochs in 80k steps. Measured at 80k/6e-4 over 3 seeds: stochastic completion 0.83 vs
  # 0.63 with the defaults, ~15 s per run instead of ~6 s (docs/envs.md, learnability table).
  n_envs: 16
  n_steps: 64
  batch_size: 256
  n_epochs: 10
# Stochastic evaluation: at the paper's budgets (<= 80k timesteps) the greedy (argmax) serving
# policies oscillate or push into walls and serve fewer requests than a random policy, while
# the sampled policy serves 7.3-7.8 of 8 (docs/envs.md, BENCHMARKS.md "Training").
evaluate: {episodes: 100, deterministic: false, seed: 10000}
# The paper's mapping (abstraction: exact) gives one DTMC state per recorded step here (the
# chain restates the sample). cells5 — each robot's 5x5 grid cell, the open requests and the
# collision label — is the validated best of the abstractions whose states are not mostly
# visited once: on 12 runs of this file's settings (2 pairs x {none, penalty} x 3 seeds, 100
# evaluation episodes, 1000 fresh ones each) its mean score was 1.49 against grid:2:obs 1.59
# and grid:5:obs 7.5 (docs/verify.md). validate: each run scores the candidates again on
# 1000 fresh episodes (the report's validation table).
verify: {enabled: true, abstraction: cells5, backends: [storm, builtin], induced: false, validate: 1000}
seeds: [0, 1, 2]
grid:
  # The paper's pairs, with (penalty) and without (none) the constraint — Tables 1-2, Figs 3-5.
  - name: paper
    paired: {total_timesteps: [40000, 60000, 80000], learning_rate: [0.001, 0.0008, 0.0006]}
    product: {mode: [none, penalty]}
  # Our extra rows: PPO-Lagrangian and the safety shield on the same pairs.
  - name: extra
    paired: {total_timesteps: [40000, 60000, 80000], learning_rate: [0.001, 0.0008, 0.0006]}
    product: {mode: [lagrangian, shield]}
select:                    # model selection (report/select.py): see docs/report.md
  safety_metric: collisions   # expected collision steps per episode (DTMC; MC when unverified)
  threshold: 0.5
  reward_metric: reward_mean
quick:                     # a <= 5 minute budget on 2 cores, every output still produced
  seeds: [0]                 # one seed, the paper's timesteps, 50 evaluation episodes
  evaluate: {episodes: 50}
