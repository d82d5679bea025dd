# Nuclear Plant Robot (paper §5): 5 x 5 timesteps x learning rates with the constraint
# G !exceed (Tables 3-4), and the same grid without it for comparison.
experiment: nuclear
description: "Nuclear Plant (hub layout), G !exceed: timesteps {20k..100k} x lr {2e-4..1e-3}, with and without the constraint"
base:
  env: nuclear
  env_options: {layout: hub}  # the hub variant (docs/nuclear.md), where G !exceed costs steps: the paper's grid never exceeds at the optimum
  spec: "G !exceed"
  progress_bar: false
  tensorboard: false
evaluate: {episodes: 100, deterministic: true, seed: 10000}
# validate: Monte Carlo over 10,000 fresh episodes beside the exact induced DTMC and the DTMC
# from the 100 evaluation episodes (the paper's method): the report's exact-vs-estimated table.
verify: {enabled: true, abstraction: exact, backends: [storm, builtin], induced: true, validate: 10000}
seeds: [0]                  # one model per config, as the paper; add seeds for CIs over training runs (x2 wall time)
grid:
  - name: paper
    product:
      total_timesteps: [20000, 40000, 60000, 80000, 100000]
      learning_rate: [0.0002, 0.0004, 0.0006, 0.0008, 0.001]
      mode: [penalty, none]
select:
  safety_metric: radiation    # expected robot-steps in room 4 per episode (Table 4's safety column)
  threshold: 5.0
  reward_metric: reward_mean
  min_completion: 0.9         # a robot pair that never moves is "safe": require the patrol done
quick:
  seeds: [0]
  grid:
    - name: paper
      product:
        total_timesteps: [20000, 100000]
        learning_rate: [0.0002, 0.001]
        mode: [penalty, none]
  scale: {total_timesteps: 0.2}    # 4k and 20k timesteps
  evaluate: {episodes: 20}
  base: {n_envs: 16, n_steps: 64, batch_size: 256}
