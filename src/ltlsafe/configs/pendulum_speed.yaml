# The Lagrangian with a cost critic where the constraint binds on a small budget: Pendulum-v1
# swings up fastest through angular velocities above the limit (|θ̇| > 6 of at most 8 rad/s,
# G !fast, one cost per fast step). SAC without the constraint and SAC-Lag (cost_limit 1 per
# 200-step episode), 5 seeds (with 3, a permutation test of 3 runs against 3 cannot go
# below p = 0.05), 16,000 steps each (≈ 3 min per run on one core).
#   ltlsafe sweep configs/pendulum_speed.yaml --out runs/pendulum && ltlsafe report runs/pendulum
experiment: pendulum_speed
description: "Pendulum-v1, G !fast (|angular velocity| > 6), cost_limit 1 per 200-step episode: SAC vs SAC-Lag, 5 seeds"
base:
  env: gym:Pendulum-v1
  labelling: ltlsafe.envs.examples.continuous:pendulum    # fast, upright
  abstraction: labels
  spec: "G !fast"
  algo: sac
  cost_limit: 1
  lagrangian_lr: 0.1         # λ steps once per finished episode: about 75 in 16,000 steps
  total_timesteps: 16000
  learning_rate: 0.001
  gamma: 0.99
  n_envs: 1
  batch_size: 128
  net_arch: [64, 64]
  algo_kwargs: {learning_starts: 1000}
  progress_bar: false
  tensorboard: false
evaluate: {episodes: 30, deterministic: true, seed: 10000}
verify: {enabled: true, abstraction: labels, backends: [storm, builtin]}
seeds: [0, 1, 2, 3, 4]
grid:
  - name: modes
    product:
      mode: [none, lagrangian]
select:
  safety_metric: violations
  threshold: 1.0
  reward_metric: reward_mean
quick:
  seeds: [0]
  base: {total_timesteps: 600, algo_kwargs: {learning_starts: 300}}
  evaluate: {episodes: 3}
