# The anchor's side of ours (benchmarks/anchor.py): the paper's appendix row for Return Capping on the continuous
# Guarded Maze, trained with SB3's PPO update, nothing added. It is pinned here (RL Zoo --conf-file) so that the
# anchor's record does not move when the shipped row in hyperparams/capped_ppo.yml changes.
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
  cvar_alpha: 0.05
  cap_eta: 0.2
  min_cap: -151.0
