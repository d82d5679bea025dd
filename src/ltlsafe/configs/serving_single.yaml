# One Serving Robots training run (paper §3.3.1): the paper's best pair, 80k steps at lr 6e-4,
# trained on G !collision with the paper's method (a penalty per collision step).
#   ltlsafe train --config configs/serving_single.yaml --out runs/single/serving
#   ltlsafe train --config configs/serving_single.yaml --set mode=shield --set seed=1
#   ltlsafe evaluate runs/single/serving --episodes 100
# Every key is listed with its default by `ltlsafe train --help`.
env: serving
env_options: {}            # ServingRobotsCore options, e.g. {max_steps: 200, quota: 8}
spec: "G !collision"
mode: penalty              # none | penalty | lagrangian | shield
penalty_coef: 1.0          # per collision step (the env's own collision_penalty is 0.5)
policy: ""                 # "" = the environment's own (ServingPolicy); or MlpPolicy
lagrangian_init: 0.001     # mode lagrangian: λ0, its learning rate and the per-episode budget
lagrangian_lr: 0.035
cost_limit: 0.0
total_timesteps: 80000
learning_rate: 0.0006
seed: 0
n_envs: 32                 # PPO on 32 numpy-batched copies: fast on 2 cores and 78 updates
n_steps: 32                # in 80k steps (BENCHMARKS.md, Training)
batch_size: 512
n_epochs: 5
gamma: 0.95
