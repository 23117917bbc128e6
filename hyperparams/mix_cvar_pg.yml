# MIX (Luo et al. 2024): CVaR-PG on a mixture of a frozen risk-neutral PPO policy and a trained one.
# The risk-neutral model is a path, so it is not part of any row: give it on the command line, e.g.
#   python -m rl_zoo3.train --algo mix_cvar_pg --env CappedLunarLander-v0 \
#     -params risk_neutral_model:"'logs/ppo/CappedLunarLander-v0_1/CappedLunarLander-v0.zip'"
# (MixCVaRPG raises a clear error if it is missing.) The default row lets other envs run with -params only.
# Networks as in the reference code (separate 256-256 ReLU MLPs, one Adam); fused Adam is the same update,
# faster on CPU.

default:
  n_timesteps: !!float 1e6
  policy: "MlpPolicy"

CappedLunarLander-v0:
  n_timesteps: !!float 1.5e6
  n_envs: 1               # 10000 steps per update (150 updates); one env copy, so at most one episode per rollout
  n_steps: 10000          # straddles the rollout boundary (CVaR-PG drops it)
  batch_size: 2000
  n_epochs: 1
  policy: "MlpPolicy"
  learning_rate: !!float 1e-3
  max_grad_norm: 1.0
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), activation_fn=nn.ReLU, optimizer_kwargs=dict(fused=True))"
  cvar_alpha: 0.2
