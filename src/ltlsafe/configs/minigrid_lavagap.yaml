# Bring your own environment (docs/own_env.md): MiniGrid's LavaGap, G !lava & F goal, trained
# with none | penalty | shield over 3 seeds. The shield predicts a candidate action's labels by
# stepping a deep copy of the environment (MiniGrid is deterministic).
#   ltlsafe sweep configs/minigrid_lavagap.yaml --out runs/minigrid && ltlsafe report runs/minigrid
#   ltlsafe train --config configs/minigrid_lavagap.yaml --set mode=shield --out runs/one
# Needs the optional packages: pip install 'ltlsafe[envs]'.
experiment: minigrid_lavagap
description: "MiniGrid-LavaGapS7-v0, G !lava & F goal: none vs penalty vs shield (deepcopy shield), 3 seeds"
base:
  env: gym:MiniGrid-LavaGapS7-v0
  wrappers: [minigrid.wrappers:ImgObsWrapper]          # the 7x7x3 egocentric view (147 numbers)
  labelling: ltlsafe.envs.examples.minigrid:labels     # lava, goal + the agent's cell and direction
  abstraction: ltlsafe.envs.examples.minigrid:cell_and_direction
  spec: "G !lava & F goal"
  penalty_coef: 1.0          # per lava step: as much as the best goal reward
  shield_simulate: true      # the shield steps a copy per candidate (deterministic environment)
  policy: MlpPolicy
  total_timesteps: 150000
  learning_rate: 0.0005
  n_envs: 8
  n_steps: 128
  batch_size: 256
  n_epochs: 4
  gamma: 0.99
  ent_coef: 0.01
  progress_bar: false
  tensorboard: false
evaluate: {episodes: 100, deterministic: false, seed: 10000}  # sampled actions: greedy MiniGrid policies can loop in place
verify: {enabled: true, abstraction: "ltlsafe.envs.examples.minigrid:cell_and_direction", backends: [builtin]}
seeds: [0, 1, 2]
grid:
  - name: modes
    product:
      mode: [none, penalty, shield]
select:
  safety_metric: violations
  threshold: 0.0
  reward_metric: reward_mean
quick:
  seeds: [0]
  scale: {total_timesteps: 0.2}
  evaluate: {episodes: 20}
