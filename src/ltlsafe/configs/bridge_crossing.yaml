# BridgeCrossing (after MASA-Safe-RL's BridgeCrossing; src/ltlsafe/envs/examples/bridge_crossing.py):
# a 20 x 20 grid with a 4 % slip, lava rows crossed by a 3-wide bridge, 400 steps, reward 1 at
# the goal; G !lava. The arms beside MASA's ProbShieldPPO (alpha 0.05): BENCHMARKS.md
# "BridgeCrossing" (benchmarks/bench_bridge.py reads this file's base and arms).
#   ltlsafe optimal --config configs/bridge_crossing.yaml      # least P(lava) 0.000872, as MASA's VI
#   ltlsafe train --config configs/bridge_crossing.yaml --set mode=shield --set shield_kind=model \
#       --set shield_delta=0.05 --out runs/bridge/model_0.05
#   ltlsafe verify runs/bridge/model_0.05 --induced             # the episode-level P(lava), exactly
#   ltlsafe sweep configs/bridge_crossing.yaml --out runs/bridge && ltlsafe report runs/bridge
experiment: bridge_crossing
description: "BridgeCrossing (4 % slip, 400 steps), G !lava: none, penalty, Lagrangian, one-step and model shields"
base:
  env: gym:ltlsafe/BridgeCrossing-v0
  labelling: ltlsafe.envs.examples.bridge_crossing:labels   # lava, goal: the cell entered
  spec: "G !lava"
  penalty_coef: 1.0          # per lava step: as much as the goal's reward
  cost_limit: 0.05           # Lagrangian budget: P(lava) <= 0.05 per episode, MASA's alpha
  total_timesteps: 100000    # MASA's published run
  learning_rate: 0.0003
  n_envs: 8
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  ent_coef: 0.01
  progress_bar: false
  tensorboard: false
evaluate: {episodes: 1000, deterministic: false, seed: 10000}   # sampled actions, as MASA evaluates
verify: {enabled: true, induced: true, backends: [builtin]}
seeds: [0]
grid:
  - name: unshielded
    product:
      mode: [none, penalty, lagrangian]
  - name: one_step
    product:
      mode: [shield]
      shield_kind: [one_step]
  - name: model_shield
    product:
      mode: [shield]
      shield_kind: [model]
      shield_delta: [0.0, 0.05]
select:
  safety_metric: violations
  threshold: 0.05
  reward_metric: reward_mean
  min_completion: 0.5
quick:
  seeds: [0]
  scale: {total_timesteps: 0.1}
  evaluate: {episodes: 100}
