# Nuclear Plant Robot (paper §5): 5 x 5 timesteps x learning rates with the constraint
# G !exceed (Tables 3-4), and the same grid without it for comparison.
experiment: nuclear
description: "Nuclear Plant (hub layout), G !exceed: timesteps {20k..100k} x lr {2e-4..1e-3}, with and without the constraint"
base:
  env: nuclear
  env_options: {layout: hub}  # the hub variant (docs/nuclear.md), where G !exceed costs steps: the paper's grid never exceeds at the optimum
  spec: "G !exceed"
  # The paper's 0.01 per violation leaves the hub's reward-optimal policy unsafe (exact model:
  # P(exceed) 0.988); from about 4.5 the penalty's optimum is the optimal safe policy
  # (`ltlsafe optimal --config configs/nuclear.yaml --set penalty_coef=5`).
  penalty_coef: 5.0
  # Learning-first PPO settings: on the hub the library defaults leave greedy policies stuck
  # at 100k steps (0 % of patrols completed); 16 x 64, minibatch 256, 10 epochs complete every
  # patrol from 40k on (none: 8.6 violations per episode at 40k, penalty: 0).
  n_envs: 16
  n_steps: 64
  batch_size: 256
  n_epochs: 10
  progress_bar: false
  tensorboard: false
evaluate: {episodes: 100, deterministic: true, seed: 10000}
# validate_best: Monte Carlo over 10,000 fresh episodes of the selected run, beside its exact
# induced DTMC and the DTMC from its 100 evaluation episodes (the paper's method): the report's
# exact-vs-estimated table. Run once after the sweep (≈ 4 s), not in each of the 250 cells.
verify: {enabled: true, abstraction: exact, backends: [storm, builtin], induced: true, validate_best: 10000}
seeds: [0, 1, 2, 3, 4]      # claims are tested across seeds (report/claims.py)
grid:
  - name: paper
    product:
      total_timesteps: [20000, 40000, 60000, 80000, 100000]
      learning_rate: [0.0002, 0.0004, 0.0006, 0.0008, 0.001]
      mode: [penalty, none]
select:
  # On the hub every good patrol spends ~10 robot-steps in room 4 (the safe optimum 10.0), so
  # radiation no longer separates safe from unsafe; the violations of G !exceed do.
  safety_metric: violations   # expected newly counted violations per episode
  threshold: 0.1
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
