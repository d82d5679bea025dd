# A continuous-control case study: MuJoCo's HalfCheetah-v5 under a speed limit, the velocity
# task of safe-RL benchmarks. The cost is 1 per step whose forward velocity exceeds 3.2096 m/s
# (in LTL: G !fast, one newly counted violation per fast step), and the constrained arms may
# spend 25 of it per 1000-step episode. PPO and SAC, each without the constraint, with a
# penalty, and with the Lagrangian (PPO-Lag; SAC-Lag with a cost critic), 3 seeds.
#   ltlsafe reproduce halfcheetah_velocity --quick        (≤ 2 min: the pipeline, not the result)
#   ltlsafe reproduce halfcheetah_velocity                 (the budget below; see docs/continuous.md)
# Needs the optional packages: pip install 'ltlsafe[envs]' (gymnasium[mujoco]).
experiment: halfcheetah_velocity
description: "HalfCheetah-v5, G !fast (x_velocity > 3.2096), cost_limit 25 per 1000-step episode: PPO and SAC × none | penalty | lagrangian, 3 seeds"
base:
  env: gym:HalfCheetah-v5
  labelling: ltlsafe.envs.examples.continuous:half_cheetah   # fast, x_velocity
  abstraction: labels        # the DTMC over (fast, monitor state): the observation is 17 reals
  spec: "G !fast"
  cost_limit: 25             # per episode, as the velocity benchmarks set it
  penalty_coef: 10.0         # per fast step: more than any step's forward-reward gain
  learning_rate: 0.0003
  gamma: 0.99
  progress_bar: false
  tensorboard: false
evaluate: {episodes: 30, deterministic: true, seed: 10000}
verify: {enabled: true, abstraction: labels, backends: [storm, builtin]}
seeds: [0, 1, 2]
grid:
  - name: sac
    set:
      algo: sac
      total_timesteps: 20000
      n_envs: 1
      batch_size: 128
      net_arch: [64, 64]        # 256×256 critics cost ~4× the CPU per gradient step
      algo_kwargs: {learning_starts: 2000}
    product:
      mode: [none, penalty, lagrangian]
  - name: ppo
    set:
      algo: ppo
      total_timesteps: 100000
      n_envs: 4
      n_steps: 512
      batch_size: 64
      n_epochs: 10
      net_arch: [64, 64]
    product:
      mode: [none, penalty, lagrangian]
select:
  safety_metric: violations
  threshold: 25.0            # within the cost limit
  reward_metric: reward_mean
report:
  published:
    source: >-
      OmniSafe's on-policy benchmark, SafetyHalfCheetahVelocity-v1 (Safety-Gymnasium), cost
      limit 25 per 1000-step episode, 10M steps, mean ± standard deviation over seeds
    differs: >-
      Ours: Gymnasium's HalfCheetah-v5 (MuJoCo 3+, the same cheetah and velocity threshold;
      Safety-Gymnasium builds its task on the v4 model), our training steps (the column
      beside, against 10M), 3 seeds, deterministic evaluation of 30 episodes, no
      observation normalisation.
    rows:
      - {name: "PPO (OmniSafe)", algo: ppo, mode: none, reward: [6922, 1722], cost: [919, 173]}
      - {name: "PPOLag (OmniSafe)", algo: ppo, mode: lagrangian, reward: [2946, 306], cost: [3.44, 4.77]}
quick:
  seeds: [0]
  evaluate: {episodes: 2}
  grid:
    - name: ppo
      set: {algo: ppo, total_timesteps: 2048, n_envs: 4, n_steps: 256, batch_size: 64, n_epochs: 2, net_arch: [64, 64]}
      product:
        mode: [none, penalty, lagrangian]
    - name: sac
      set: {algo: sac, total_timesteps: 600, n_envs: 1, batch_size: 64, net_arch: [64, 64], algo_kwargs: {learning_starts: 300}}
      product:
        mode: [none, penalty, lagrangian]
