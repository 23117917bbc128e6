# Return Capping (CappedPPO), from the paper's appendix tables (Mead et al. 2025, Appendices B-F).
# Steps per update = n_envs * n_steps. Caps are in raw return units.
# Networks as in the reference code (separate 256-256 ReLU MLPs, one Adam); fused Adam is the same update,
# faster on CPU.

default:
  n_timesteps: !!float 1e6
  policy: "MlpPolicy"

CappedBetting-v0:
  n_timesteps: !!float 1e6
  n_envs: 10
  # The paper's 500 (5,000 env steps per update), here 2,000: each batch CVaR and cap step averages over more tail
  # episodes (results: benchmarks/RESULTS.md).
  n_steps: 2000           # 10 * 2000 = 20000 env steps per update
  batch_size: 50
  # The paper's 5 epochs, here 10; an update costs about twice as much (results: benchmarks/RESULTS.md).
  n_epochs: 10
  policy: "MlpPolicy"
  gamma: 0.99
  gae_lambda: 0.95
  # The paper's constant 1e-3, here decayed linearly to 0 (results: benchmarks/RESULTS.md).
  learning_rate: lin_1e-3
  clip_range: 0.2
  ent_coef: !!float 1e-5
  # From 400k steps (after the cap's climb) ent_coef -0.03, an entropy penalty that sharpens the stochastic policy
  # toward its greedy version; the paper keeps 1e-5 throughout (results: benchmarks/RESULTS.md).
  callback:
    - sb3_cvar.callbacks.EntropyCoefficientSchedule:
        schedule: {400000: -0.03}
  max_grad_norm: 1.0
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), activation_fn=nn.ReLU, optimizer_kwargs=dict(fused=True))"
  cvar_alpha: 0.2
  # The paper's η is 0.2, here 1 (the cap is the last batch's VaR): with 0.2 the cap climbs from 0 toward the
  # optimal VaR too slowly (results: benchmarks/RESULTS.md).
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

# The paper's appendix row, unmasked as the paper's code is on this maze, trained with the reference code's PPO update
# (training_options and vf_coef below, PyTorch's default initialisation: ortho_init=False), as the maze and vehicle
# rows of maskable_capped_ppo.yml are. With SB3's update instead (benchmarks/anchor_row.yml) the same row stays on the
# guard route on most seeds where the paper's code leaves it (benchmarks/results/anchor.md).
CappedGuardedMaze-v0:
  n_timesteps: !!float 1e6
  n_envs: 10
  n_steps: 1000            # 10 * 1000 = 10000 env steps per update
  batch_size: 50
  n_epochs: 6
  policy: "MlpPolicy"
  gamma: 0.99
  gae_lambda: 0.95
  # The paper's constant rate. Decayed linearly to 0 (lin_1e-3) it passed a screen and missed on blocks 4000 (both
  # guards), so it was taken out again (results: benchmarks/RESULTS.md).
  learning_rate: !!float 1e-3
  clip_range: 0.2
  ent_coef: !!float 1e-5
  max_grad_norm: 1.0
  # Adam's eps 1e-5, SB3's PPO default (a row that sets optimizer_kwargs gets PyTorch's 1e-8 unless it says so):
  # against the late falls after one oversized update of a near-deterministic policy (benchmarks/RESULTS.md).
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), activation_fn=nn.ReLU, ortho_init=False, optimizer_kwargs=dict(fused=True, eps=1e-5))"
  cvar_alpha: 0.05
  cap_eta: 0.2
  # The minimum cap the paper used against its baselines: conservative.
  # Its other two: -3.7 (VaR of the optimal guard-avoiding route) and -54 (CVaR of the expected-value policy).
  min_cap: -151.0
  # The cap starts at 16, above every return, and comes down by cap_eta from the first update (the paper's starts
  # at the minimum cap): started low, the cap can settle where more than alpha of the episodes time out at the same
  # return, and the CVaR stays flat there (benchmarks/RESULTS.md).
  initial_cap: 16.0
  training_options:
    reward_scale: 0.00390625
    advantage_normalization: "rollout"
    recompute_advantages: True
    value_loss: "huber"
  vf_coef: 1.0

# Continuing CVaR-PPO's model after its first 50k steps (RL Zoo -i, -n 50000; README) avoids an early commitment
# to the guard route (results: benchmarks/RESULTS.md).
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
  # Adam's eps 1e-5 (SB3 sets it for PPO only without optimizer_kwargs): at the optimum every return is -4 and the
  # gradients are near 0, so with PyTorch's 1e-8 one deviating episode moves every weight by a full step.
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), activation_fn=nn.ReLU, ortho_init=False, optimizer_kwargs=dict(fused=True, eps=1e-5))"
  cvar_alpha: 0.2
  cap_eta: 0.2
  # The minimum cap the paper used against its baselines: conservative.
  # Its other two: -4 (VaR of the optimal guard-avoiding route) and -40 (CVaR of the expected-value policy).
  min_cap: -90.0
  # Training as in the paper's reference-code PPO (rewards / 256, advantages standardised per rollout and recomputed
  # every epoch, smooth-L1 value loss with weight 1, PyTorch's default init), the advantages' std floored at 1 (raw
  # units; results: benchmarks/RESULTS.md).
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
  # Decayed linearly to 0 (the paper: a constant 1e-3): small late steps keep a good policy from collapsing.
  learning_rate: lin_1e-3
  clip_range: 0.2
  ent_coef: !!float 1e-5
  max_grad_norm: 1.0
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), activation_fn=nn.ReLU, optimizer_kwargs=dict(fused=True))"
  cvar_alpha: 0.2
  cap_eta: 0.8
  # The minimum cap the paper used against its baselines: CVaR of the expected-value (risk-neutral) policy.
  # Its other two: 270 (VaR of the optimal CVaR policy) and -128 (conservative).
  min_cap: 200.0
