# Return Capping (CappedPPO), from the paper's appendix tables (Mead et al. 2025, Appendices B-F).
# Steps per update = n_envs * n_steps. Caps are in raw return units.
# Networks as in the reference code (separate 256-256 ReLU MLPs, one Adam); fused Adam is the same update, faster on CPU.

default:
  n_timesteps: !!float 1e6
  policy: "MlpPolicy"

CappedBetting-v0:
  n_timesteps: !!float 1e6
  n_envs: 10
  # The paper's 500 (5,000 env steps per update), here 2,000: 20,000 per update (study arm eta_1_lin_lr_ep_10_20k)
  # average more tail episodes into each batch CVaR and cap step, with the entropy penalty below.
  n_steps: 2000           # 10 * 2000 = 20000 env steps per update
  batch_size: 50
  # The paper's 5 epochs, doubled (study arm eta_1_lin_lr_ep_10): over 5 seeds 4.72 at p = 0.8 against 3.66 with 5,
  # and 19.63 at p = 0.88 against 19.24 (benchmarks/results/study.md); an update costs about twice as much.
  n_epochs: 10
  policy: "MlpPolicy"
  gamma: 0.99
  gae_lambda: 0.95
  # The paper's constant 1e-3, decayed linearly to 0 here (study arm eta_1_lin_lr): over 5 seeds 19.24 at p = 0.88
  # against 18.03 with the constant rate, and 3.66 against 3.60 at p = 0.8 (benchmarks/results/study.md).
  learning_rate: lin_1e-3
  clip_range: 0.2
  ent_coef: !!float 1e-5
  # From 400k steps (after the cap's climb) an entropy penalty of 0.03 sharpens the policy: without it the final
  # policies' greedy versions were 1.3-2.1 above them in exact CVaR (study arm eta_1_lin_lr_ep_10_20k_sharpen_0.03;
  # benchmarks/results/study.md, betting_gap.md). Over 5 seeds 20.59 at p = 0.88 against 19.63 before, and 4.54 at
  # p = 0.8 against 4.72 (within one standard error, 0.32: the tenth session's rule in benchmarks/study.py).
  callback:
    - sb3_cvar.callbacks.EntropyCoefficientSchedule:
        schedule: {400000: -0.03}
  max_grad_norm: 1.0
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), activation_fn=nn.ReLU, optimizer_kwargs=dict(fused=True))"
  cvar_alpha: 0.2
  # The paper's η is 0.2. The study (arm eta_1; benchmarks/results/betting_gap.md's cap map) found the cap climbs
  # toward the optimal VaR too slowly from 0 at p = 0.8: η 1 (the cap is the last batch's VaR) gives 3.60 over 5
  # seeds against 3.0, and 18.03 at p = 0.88 against 17.1.
  cap_eta: 1.0
  # The minimum cap the paper used against its baselines: conservative (never bet).
  # Its other two: 16 (VaR of the optimal CVaR policy) and -16 (CVaR of the expected-value policy).
  min_cap: 0.0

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
  cvar_alpha: 0.05
  cap_eta: 0.6
  # The minimum cap the paper used against its baselines: CVaR of the random policy.
  # Its other two: 27 (VaR of the optimal all-lane route) and 6 (CVaR of the expected-value policy).
  min_cap: -256.0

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
  # The minimum cap the paper used against its baselines: conservative.
  # Its other two: -3.7 (VaR of the optimal guard-avoiding route) and -54 (CVaR of the expected-value policy).
  min_cap: -151.0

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
  # Adam's eps 1e-5 (SB3 sets 1e-5 for PPO only when optimizer_kwargs is not given): at the optimum every return is
  # -4 and the gradients are near 0; with PyTorch's 1e-8 the first deviating episode then moves every weight by a full
  # step and breaks the policy (benchmarks/study_findings.md, fourteenth session).
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), activation_fn=nn.ReLU, ortho_init=False, optimizer_kwargs=dict(fused=True, eps=1e-5))"
  cvar_alpha: 0.2
  cap_eta: 0.2
  # The minimum cap the paper used against its baselines: conservative.
  # Its other two: -4 (VaR of the optimal guard-avoiding route) and -40 (CVaR of the expected-value policy).
  min_cap: -90.0
  # Training: the paper's reference-code PPO (rewards / 256, advantages standardised over the rollout and recomputed
  # every epoch, smooth-L1 value loss with weight 1, PyTorch's default initialisation), the advantages' std floored
  # at 1 (raw units). Results: benchmarks/RESULTS.md.
  training_options:
    reward_scale: 0.00390625
    advantage_normalization: "rollout"
    advantage_std_floor: 1.0
    recompute_advantages: True
    value_loss: "huber"
  vf_coef: 1.0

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
  cap_eta: 0.8
  # The minimum cap the paper used against its baselines: CVaR of the expected-value (risk-neutral) policy.
  # Its other two: 270 (VaR of the optimal CVaR policy) and -128 (conservative).
  min_cap: 200.0
