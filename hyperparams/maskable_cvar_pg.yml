# CVaR-PG with invalid-action masking (MaskableCVaRPG), for the envs that expose action_masks(): the like-for-like
# baseline for maskable_capped_ppo. The rows are CVaR-PG's (the paper's appendix tables).

default:
  n_timesteps: !!float 1e6
  policy: "MlpPolicy"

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
