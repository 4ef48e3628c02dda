# rl-zoo3 hyper-parameters of TabularQ ("tabq") for gymnasium's tabular and classic-control
# envs; `python -m sb3_tabq.zoo train --algo tabq --env ENV_ID` reads them. Every key except
# n_timesteps, n_envs, env_kwargs and policy is a TabularQ keyword; schedules are written with
# the DQN-style keywords (exploration_initial_eps/final_eps/fraction, learning_rate_initial/
# final/fraction): a linear move from the initial to the final value over the given fraction
# of training (default: all of it). Constants too (initial = final), so that the values of an
# --optimize trial (train --trial-id N) replace them.

FrozenLake-v1:  # slippery 4x4 lake; the optimal policy reaches the goal ~74 % of the time
  n_timesteps: 200000
  policy: TabularQPolicy
  gamma: 0.99
  learning_rate_initial: 0.1
  learning_rate_final: 0.01
  exploration_initial_eps: 1.0
  exploration_final_eps: 0.05
  exploration_fraction: 0.5

FrozenLake8x8-v1:
  n_timesteps: 1000000
  policy: TabularQPolicy
  gamma: 0.99
  learning_rate_initial: 0.1
  learning_rate_final: 0.01
  exploration_initial_eps: 1.0
  exploration_final_eps: 0.05
  exploration_fraction: 0.5

Taxi-v4:  # 500 states x 6 actions; an optimal episode returns about +8
  n_timesteps: 200000
  policy: TabularQPolicy
  gamma: 0.99
  learning_rate_initial: 0.5  # constant
  learning_rate_final: 0.5
  exploration_initial_eps: 1.0
  exploration_final_eps: 0.05
  exploration_fraction: 0.5

CliffWalking-v1:  # the optimal path along the cliff returns -13
  n_timesteps: 50000
  policy: TabularQPolicy
  gamma: 1.0
  learning_rate_initial: 0.5  # constant
  learning_rate_final: 0.5
  exploration_initial_eps: 0.5
  exploration_final_eps: 0.05
  exploration_fraction: 0.5

CartPole-v1:  # Box observations binned: [x, x_dot, theta, theta_dot]
  n_timesteps: 100000
  policy: TabularQPolicy
  gamma: 0.99
  # x and x_dot are not discretised (one cell each); theta (null) gets n_bins uniform cells
  # over the space's +-0.42 rad, 0.07 rad each, six of them within the +-0.21 rad where an
  # episode ends; theta_dot 3 cells. The outer cells catch what lies beyond the edges.
  # --optimize samples n_bins.
  obs_edges:
    - [-4.8, 4.8]
    - [-10.0, 10.0]
    - null
    - [-3.0, -0.5, 0.5, 3.0]
  n_bins: 12
  learning_rate_initial: 0.5
  learning_rate_final: 0.05
  exploration_initial_eps: 0.5
  exploration_final_eps: 0.01
  exploration_fraction: 0.5
