# CVaR-PPO (PPO on the worst-alpha episodes of each rollout), from the paper's appendix tables.
# Steps per update = n_envs * n_steps *collected* steps; only about alpha of them enter the loss.
# Networks as in the reference code (separate 256-256 ReLU MLPs, one Adam); fused Adam is the same update,
# faster on CPU.

default:
  n_timesteps: !!float 1e6
  policy: "MlpPolicy"

CappedBetting-v0:
  n_timesteps: !!float 1e6
  n_envs: 10
  # The paper's 500 (5,000 env steps per update), here 2,000, with the entropy penalty below, as in Return Capping's
  # betting row (capped_ppo.yml), so both train alike (results: benchmarks/RESULTS.md).
  n_steps: 2000           # 10 * 2000 = 20000 env steps per update
  batch_size: 50
  # The paper's 5 epochs and constant 1e-3, here 10 epochs and a linear decay to 0, as in Return Capping's betting
  # row (results: benchmarks/RESULTS.md).
  n_epochs: 10
  policy: "MlpPolicy"
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: lin_1e-3
  clip_range: 0.2
  ent_coef: !!float 1e-5
  # From 400k steps ent_coef -0.03 (an entropy penalty), as in Return Capping's row; the paper keeps 1e-5 throughout.
  callback:
    - sb3_cvar.callbacks.EntropyCoefficientSchedule:
        schedule: {400000: -0.03}
  max_grad_norm: 1.0
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), activation_fn=nn.ReLU, optimizer_kwargs=dict(fused=True))"
  cvar_alpha: 0.2

CappedAutonomousVehicle-v0:
  n_timesteps: !!float 4e5
  n_envs: 4
  n_steps: 500            # 4 * 500 = 2000 env steps per update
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
  cvar_alpha: 0.05

CappedGuardedMaze-v0:
  n_timesteps: !!float 2e6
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

CappedGuardedMazeDiscrete-v0:
  n_timesteps: !!float 2e5
  n_envs: 4
  n_steps: 1250            # 4 * 1250 = 5000 env steps per update
  batch_size: 50
  n_epochs: 6
  policy: "MlpPolicy"
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 1e-3
  clip_range: 0.2
  ent_coef: !!float 1e-5
  max_grad_norm: 1.0
  # Adam's eps 1e-5 as in capped_ppo.yml's row, so that Return Capping can continue this row's model (RL Zoo -i;
  # SB3 loads a model only with the policy_kwargs it was saved with): benchmarks/evaluation.md.
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), activation_fn=nn.ReLU, ortho_init=False, optimizer_kwargs=dict(fused=True, eps=1e-5))"
  cvar_alpha: 0.2
  # Training as in the paper's reference-code PPO (rewards / 256, advantages standardised per rollout and recomputed
  # every epoch, smooth-L1 value loss with weight 1, minibatches drawn with replacement, PyTorch's default init), the
  # advantages' std floored at 1 (raw units) and KL early stopping (results: benchmarks/RESULTS.md).
  training_options:
    reward_scale: 0.00390625
    advantage_normalization: "rollout"
    advantage_std_floor: 1.0
    recompute_advantages: True
    value_loss: "huber"
    minibatch_sampling: "replacement"
  vf_coef: 1.0
  target_kl: 0.02

CappedLunarLander-v0:
  n_timesteps: !!float 1.5e6
  n_envs: 8
  n_steps: 1250            # 8 * 1250 = 10000 env steps per update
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
  cvar_alpha: 0.2
  # The paper's reference-code PPO update, as the other CVaR-PPO rows: rewards / 256, advantages standardised over
  # the whole rollout before the worst-alpha selection and recomputed every epoch, smooth-L1 value loss with weight 1.
  # SB3's update standardises the selected transitions' advantages among themselves (results: benchmarks/RESULTS.md).
  training_options:
    reward_scale: 0.00390625
    advantage_normalization: "rollout"
    recompute_advantages: True
    value_loss: "huber"
  vf_coef: 1.0
