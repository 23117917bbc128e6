# Expected-value PPO with invalid-action masking (sb3-contrib's MaskablePPO, RL Zoo's ppo_mask) on this package's
# envs that expose action_masks(): the like-for-like expected-value baseline for maskable_capped_ppo. The rows are
# PPO's (the paper's appendix tables); used only for these envs, every other env keeps the zoo's own ppo_mask.yml.

CappedAutonomousVehicle-v0:
  n_timesteps: !!float 4e5
  n_envs: 4
  n_steps: 250            # 4 * 250 = 1000 env steps per update
  batch_size: 50
  n_epochs: 1
  policy: "MlpPolicy"
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 1e-3
  clip_range: 0.2
  ent_coef: !!float 1e-5
  max_grad_norm: 1.0
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), activation_fn=nn.ReLU, optimizer_kwargs=dict(fused=True))"

CappedGuardedMaze-v0:
  n_timesteps: !!float 1e6
  n_envs: 10
  n_steps: 1000            # 10 * 1000 = 10000 env steps per update
  batch_size: 50
  n_epochs: 6
  policy: "MlpPolicy"
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 1e-3
  clip_range: 0.2
  ent_coef: !!float 1e-5
  max_grad_norm: 1.0
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), activation_fn=nn.ReLU, optimizer_kwargs=dict(fused=True))"

CappedGuardedMazeDiscrete-v0:
  n_timesteps: !!float 1e5
  n_envs: 4
  n_steps: 250            # 4 * 250 = 1000 env steps per update
  batch_size: 50
  n_epochs: 6
  policy: "MlpPolicy"
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 1e-3
  clip_range: 0.2
  ent_coef: !!float 1e-5
  max_grad_norm: 1.0
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), activation_fn=nn.ReLU, optimizer_kwargs=dict(fused=True))"
