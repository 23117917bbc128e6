# CVaR-PG (Tamar et al. 2015, the paper's Equation 6), from the paper's appendix tables.
# Steps per update (n_envs * n_steps) are *collected* steps; only the transitions of the worst-alpha complete
# episodes enter the loss. No gamma / gae_lambda / clip / vf keys: CVaR-PG has no discounting and no critic.
# n_envs: a single env copy where episodes are long, so that at most one episode per rollout straddles the
# rollout boundary (CVaR-PG drops it: its first transitions belong to the previous rollout).
# Networks as in the reference code (separate 256-256 ReLU MLPs, one Adam); fused Adam is the same update,
# faster on CPU.

default:
  n_timesteps: !!float 1e6
  policy: "MlpPolicy"

CappedBetting-v0:
  n_timesteps: !!float 1e6
  n_envs: 10
  n_steps: 500            # 10 * 500 = 5000 env steps per update (200 updates); episodes last <= 6 steps
  batch_size: 1000
  n_epochs: 5
  policy: "MlpPolicy"
  learning_rate: !!float 1e-3
  max_grad_norm: 1.0
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), activation_fn=nn.ReLU, optimizer_kwargs=dict(fused=True))"
  cvar_alpha: 0.2

CappedAutonomousVehicle-v0:
  n_timesteps: 396000     # 66 updates (the paper: "about 400k")
  n_envs: 1
  n_steps: 6000
  batch_size: 300
  n_epochs: 1
  policy: "MlpPolicy"
  learning_rate: !!float 1e-3
  max_grad_norm: 1.0
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), activation_fn=nn.ReLU, optimizer_kwargs=dict(fused=True))"
  cvar_alpha: 0.05

CappedGuardedMaze-v0:
  n_timesteps: 660000     # 66 updates
  n_envs: 1
  n_steps: 10000
  batch_size: 500
  n_epochs: 6
  policy: "MlpPolicy"
  learning_rate: !!float 1e-3
  max_grad_norm: 1.0
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), activation_fn=nn.ReLU, optimizer_kwargs=dict(fused=True))"
  cvar_alpha: 0.05

CappedGuardedMazeDiscrete-v0:
  n_timesteps: 200000     # 40 updates
  n_envs: 1
  n_steps: 5000
  batch_size: 1000
  n_epochs: 6
  policy: "MlpPolicy"
  learning_rate: !!float 1e-3
  max_grad_norm: 1.0
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), activation_fn=nn.ReLU, optimizer_kwargs=dict(fused=True))"
  cvar_alpha: 0.2
