# Return Capping with invalid-action masking (MaskableCappedPPO, on sb3-contrib's MaskablePPO), for the envs that
# expose action_masks(). The paper's reference code masks invalid moves on its discrete maze and the vehicle, not on
# its continuous maze (an all-ones mask at every step: the paper's continuous-maze results are capped_ppo's setting);
# the rows are CappedPPO's (the paper's appendix tables). Networks as in the reference code (separate 256-256 ReLU MLPs, one Adam); fused Adam is the same
# update, faster on CPU.

default:
  n_timesteps: !!float 1e6
  policy: "MlpPolicy"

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
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), activation_fn=nn.ReLU, ortho_init=False, optimizer_kwargs=dict(fused=True))"
  cvar_alpha: 0.05
  cap_eta: 0.6
  # The minimum cap the paper used against its baselines: CVaR of the random policy.
  # Its other two: 27 (VaR of the optimal all-lane route) and 6 (CVaR of the expected-value policy).
  min_cap: -256.0
  # Not in the paper (its cap starts at the minimum cap): the cap starts at 80, the goal reward, above every return,
  # and comes down by 0.2 (up by cap_eta), so the policy learns to reach the goal before the cap is at the timeouts'
  # returns (screen ic_80_vehicle; results: benchmarks/RESULTS.md).
  initial_cap: 80.0
  cap_eta_down: 0.2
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

# Continuing masked CVaR-PPO's model after its first 400k steps (RL Zoo -i, -n 600000; README) avoids an early
# commitment to the guard route (results: benchmarks/RESULTS.md).
CappedGuardedMaze-v0:
  # The paper's appendix row (as capped_ppo.yml's, which is unmasked as the paper's code is), masked, trained with the
  # reference code's PPO update (screen reference_update_maze_masked; results: benchmarks/RESULTS.md).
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
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), activation_fn=nn.ReLU, ortho_init=False, optimizer_kwargs=dict(fused=True))"
  cvar_alpha: 0.05
  cap_eta: 0.2
  # The minimum cap the paper used against its baselines: conservative.
  # Its other two: -3.7 (VaR of the optimal guard-avoiding route) and -54 (CVaR of the expected-value policy).
  min_cap: -151.0
  # The cap starts at 16, above every return, and comes down by cap_eta from the first update (the paper's starts
  # at the minimum cap): started low, the cap can settle where more than alpha of the episodes time out at the same
  # return, and the CVaR stays flat there (benchmarks/RESULTS.md).
  initial_cap: 16.0
  # Training as in the paper's reference-code PPO: rewards / 256, advantages standardised over the rollout and
  # recomputed every epoch, smooth-L1 value loss with weight 1, PyTorch's default init (ortho_init=False).
  training_options:
    reward_scale: 0.00390625
    advantage_normalization: "rollout"
    recompute_advantages: True
    value_loss: "huber"
  vf_coef: 1.0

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
