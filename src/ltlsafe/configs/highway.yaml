# Bring your own environment (docs/own_env.md): highway-env's highway-fast-v0 with G !crashed,
# the label read from info["crashed"] by the default labelling (info's Boolean and numeric keys:
# crashed, speed, action). none vs penalty vs Lagrangian at a budget that fits ~10 minutes on
# a 2-core machine (one seed each: an illustration, not a study).
#   ltlsafe sweep configs/highway.yaml --out runs/highway && ltlsafe report runs/highway
# Needs the optional packages: pip install 'ltlsafe[envs]'.
experiment: highway
description: "highway-fast-v0, G !crashed (info['crashed']): none vs penalty vs lagrangian, a ~10-minute budget"
base:
  env: gym:highway-fast-v0
  spec: "G !crashed"
  penalty_coef: 5.0          # a crash already ends the episode; the penalty prices it beyond the lost reward
  cost_limit: 0.0            # lagrangian: no crash is the budget
  lagrangian_lr: 0.05
  policy: MlpPolicy
  total_timesteps: 6000
  learning_rate: 0.0005
  n_envs: 4
  n_steps: 64
  batch_size: 64
  n_epochs: 5
  gamma: 0.8                 # highway-env's own agents plan over a few seconds
  progress_bar: false
  tensorboard: false
evaluate: {episodes: 30, deterministic: true, seed: 10000}
verify: {enabled: true, abstraction: "grid:0.25@2,3:obs", backends: [builtin]}   # ego lane and speed
seeds: [0]
grid:
  - name: modes
    product:
      mode: [none, penalty, lagrangian]
select:
  safety_metric: violations
  threshold: 0.1
  reward_metric: reward_mean
quick:
  scale: {total_timesteps: 0.2}
  evaluate: {episodes: 10}
