"""The Return Capping training study's arms (issue 9), as data: :data:`ARMS`, one :class:`~benchmarks.studies.arms.Arm`
per arm (its name, one line of purpose, its RL Zoo ``-params``; ``retired`` when it cannot be run again).

The registry's order is the one ``--arms all`` runs and ``--help`` lists; the ``-params`` items the arms share are in
:mod:`benchmarks.studies.study_params`. Why each arm was added (the result that prompted it) and the selection rules it was run
under are in ``benchmarks/study_protocol.md``; what the runs found is in ``benchmarks/RESULTS.md`` (its training-study
section, from ``benchmarks/study_findings.md``).
"""

from __future__ import annotations

from benchmarks.studies.arms import Arm, by_name
from benchmarks.studies.study_params import (
    _BET_EP10,
    _BET_TRAINING,
    _MAZE_ROW,
    _ORTHO_OFF,
    _REFERENCE,
    _RFK,
    on_cvar,
    options,
    schedule,
)

__all__ = ["ARMS"]

#: Why the arms that named ``n_steps_schedule`` are retired.
_N_STEPS_SCHEDULE = "its n_steps_schedule was an argument of the package before issue 27, removed since"
#: The study's arms, in the order ``--arms all`` runs them: each arm's ``params`` go on top of the YAML row and
#: :data:`benchmarks.studies.study_params.SB3_TRAINING`; an arm whose items name a setting the package no longer has is
#: ``retired`` (kept as the record, never run again).
ARMS: dict[str, Arm] = by_name(
    Arm("sb3_default", "the YAML row's env settings with SB3's PPO training", ()),
    Arm("reward_scale", "rewards / 256 for learning (1)", (options(reward_scale=0.00390625),)),
    Arm("rollout_norm", "advantages standardised over the rollout (2)", (options(advantage_normalization="rollout"),)),
    Arm("no_adv_norm", "no advantage standardisation", (options(advantage_normalization="none"),)),
    Arm("recompute_adv", "GAE recomputed every epoch (3)", (options(recompute_advantages=True),)),
    Arm("huber_vf1", "smooth-L1 value loss, vf_coef 1 (4)", (options(value_loss="huber"), "vf_coef:1.0")),
    Arm("default_init", "PyTorch default initialisation (5)", (_ORTHO_OFF,)),
    Arm("replacement", "minibatches drawn with replacement (6)", (options(minibatch_sampling="replacement"),)),
    Arm("lin_lr", "linear learning-rate decay", ("learning_rate:'lin_1e-3'",)),
    Arm("reference", "(1)-(6) together: the reference code's training", (*_REFERENCE, _ORTHO_OFF)),
    Arm("scale_rollout", "(1) + (2)", (options(reward_scale=0.00390625, advantage_normalization="rollout"),)),
    Arm("scale_lin_lr", "(1) + linear learning-rate decay", (options(reward_scale=0.00390625), "learning_rate:'lin_1e-3'")),
    Arm("std_floor", "advantage std floored at 1 (raw units)", (options(advantage_std_floor=1.0),)),
    Arm("rollout_floor", "(2), std floored at 1", (options(advantage_normalization="rollout", advantage_std_floor=1.0),)),
    Arm("reference_floor", "(1)-(6), std floored at 1", (*_REFERENCE, _ORTHO_OFF, options(advantage_std_floor=1.0))),
    Arm(
        "scale_none", "(1), no advantage standardisation", (options(reward_scale=0.00390625, advantage_normalization="none"),)
    ),
    Arm("target_kl", "SB3's KL early stopping, target_kl 0.02", ("target_kl:0.02",)),
    Arm("target_kl_lin_lr", "target_kl 0.02 + linear learning-rate decay", ("target_kl:0.02", "learning_rate:'lin_1e-3'")),
    Arm("reference_floor_kl", "(1)-(6), std floor 1, target_kl 0.02", _RFK),
    Arm("rfk_ent_0.003", "reference_floor_kl, ent_coef 0.003", (*_RFK, "ent_coef:0.003")),
    Arm("rfk_eta_0.05", "reference_floor_kl, cap step η 0.05", (*_RFK, "cap_eta:0.05")),
    Arm(
        "rfk_eta_0.05_lin_lr",
        "reference_floor_kl, η 0.05, linear lr decay",
        (*_RFK, "cap_eta:0.05", "learning_rate:'lin_1e-3'"),
    ),
    Arm("rfk_ent_0.01", "reference_floor_kl, ent_coef 0.01", (*_RFK, "ent_coef:0.01")),
    Arm("eta_0.5", "cap step η 0.5", ("cap_eta:0.5",)),
    Arm("eta_1", "cap step η 1 (the cap is the last batch's VaR)", ("cap_eta:1.0",)),
    Arm("reference_uw", "(1)-(6), uncapped_weight 0.05", (*_REFERENCE, _ORTHO_OFF, "uncapped_weight:0.05")),
    Arm("rfk_uw", "reference_floor_kl, uncapped_weight 0.05", (*_RFK, "uncapped_weight:0.05")),
    Arm("reference_eta_1", "(1)-(6), cap step η 1", (*_REFERENCE, _ORTHO_OFF, "cap_eta:1.0")),
    Arm("rfk_eta_1", "reference_floor_kl, cap step η 1", (*_RFK, "cap_eta:1.0")),
    Arm(
        "tuned_13",
        "the CVaR tuning run's best trial (13)",
        (
            "learning_rate:0.0002746997780142023",
            "ent_coef:0.0038162220256912315",
            "clip_range:0.1",
            "n_epochs:5",
            "max_grad_norm:1.5072755406130507",
            "cap_eta:0.03641476696525574",
            "n_steps:32",
            "batch_size:512",
            "gamma:0.9995938559869292",
            "gae_lambda:0.9873584261407926",
            'policy_kwargs:"dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh)"',
        ),
    ),
    Arm("eta_1_lin_lr", "cap step η 1, linear lr decay", ("cap_eta:1.0", "learning_rate:'lin_1e-3'")),
    Arm(
        "eta_1_lin_lr_gamma_1", "cap step η 1, linear lr decay, γ 1", ("cap_eta:1.0", "learning_rate:'lin_1e-3'", "gamma:1.0")
    ),
    Arm("rfk_eta_1_uw_0.01", "reference_floor_kl, η 1, uncapped_weight 0.01", (*_RFK, "cap_eta:1.0", "uncapped_weight:0.01")),
    Arm("rfk_eta_0.5", "reference_floor_kl, cap step η 0.5", (*_RFK, "cap_eta:0.5")),
    Arm("rfk_eta_0.5_ic_16", "reference_floor_kl, η 0.5, initial cap 16", (*_RFK, "cap_eta:0.5", "initial_cap:16.0")),
    Arm(
        "rfk_eta_0.5_uw_0.05",
        "reference_floor_kl, η 0.5, uncapped_weight 0.05",
        (*_RFK, "cap_eta:0.5", "uncapped_weight:0.05"),
    ),
    Arm(
        "rfk_ic_16_down_0.5",
        "reference_floor_kl, η 1 up and 0.5 down, initial cap 16",
        (*_RFK, "cap_eta:1.0", "cap_eta_down:0.5", "initial_cap:16.0"),
    ),
    Arm(
        "rfk_ic_16_down_0.5_lin_lr",
        "reference_floor_kl, η 1 up and 0.5 down, initial cap 16, linear lr decay",
        (*_RFK, "cap_eta:1.0", "cap_eta_down:0.5", "initial_cap:16.0", "learning_rate:'lin_1e-3'"),
    ),
    Arm("rfk_ic_0_down_0.5", "reference_floor_kl, η 1 up and 0.5 down, initial cap 0", _MAZE_ROW),
    Arm(
        "rfk_ic_0_down_0.5_20k_late",
        "reference_floor_kl, η 1 up and 0.5 down, initial cap 0, 20,000 steps per update from 500k",
        (*_MAZE_ROW, "n_steps_schedule:{500000:2000}"),
        retired=_N_STEPS_SCHEDULE,
    ),
    Arm(
        "rfk_ic_0_down_0.5_kl_0.01",
        "reference_floor_kl, η 1 up and 0.5 down, initial cap 0, target_kl 0.01",
        (*_MAZE_ROW, "target_kl:0.01"),
    ),
    Arm(
        "rfk_ic_0_down_0.5_sharpen_0.02",
        "reference_floor_kl, η 1 up and 0.5 down, initial cap 0, entropy penalty 0.02 from 700k",
        (*_MAZE_ROW, schedule({700000: -0.02})),
    ),
    Arm(
        "rfk_ic_-20_down_0.5_sharpen_0.02",
        "reference_floor_kl, η 1 up and 0.5 down, initial cap −20, entropy penalty 0.02 from 700k",
        (*_RFK, "cap_eta:1.0", "cap_eta_down:0.5", "initial_cap:-20.0", schedule({700000: -0.02})),
    ),
    Arm(
        "rfk_ic_0_down_0.5_explore_0.01_sharpen_0.02",
        "reference_floor_kl, η 1 up and 0.5 down, initial cap 0, entropy bonus 0.01 until 700k, then penalty 0.02",
        (*_MAZE_ROW, schedule({0: 0.01, 700000: -0.02})),
    ),
    Arm(
        "rfk_ic_0_down_0.5_sharpen_at_cvar_-20",
        "reference_floor_kl, η 1 up and 0.5 down, initial cap 0, entropy penalty 0.02 once a batch CVaR reaches −20",
        (*_MAZE_ROW, on_cvar({-20: -0.02})),
    ),
    Arm(
        "rfk_ic_0_down_0.5_sharpen_0.02_after_cvar_-20",
        "reference_floor_kl, η 1 up and 0.5 down, initial cap 0, entropy penalty 0.02 from 700k once a batch CVaR reaches −20",
        (*_MAZE_ROW, on_cvar({-20: -0.02}, start=700000)),
    ),
    Arm(
        "rfk_sharpen_0.02_after_cvar_-20",
        "reference_floor_kl, entropy penalty 0.02 from 700k once a batch CVaR reaches −20",
        (*_RFK, on_cvar({-20: -0.02}, start=700000)),
    ),
    Arm(
        "rfk_explore_0.01_sharpen_0.02",
        "reference_floor_kl, entropy bonus 0.01 until 700k, then penalty 0.02",
        (*_RFK, schedule({0: 0.01, 700000: -0.02})),
    ),
    Arm("rfk_eta_0.5_ic_0", "reference_floor_kl, η 0.5, initial cap 0", (*_RFK, "cap_eta:0.5", "initial_cap:0.0")),
    Arm(
        "rfk_ic_0_down_0.5_lin_lr",
        "reference_floor_kl, η 1 up and 0.5 down, initial cap 0, linear lr decay",
        (*_MAZE_ROW, "learning_rate:'lin_1e-3'"),
    ),
    Arm(
        "rfk_ic_0_down_0.5_300k",
        "reference_floor_kl, initial cap 0, η 1 up and 0.5 down for 300k steps, then η 1",
        (*_RFK, "cap_eta:1.0", "cap_eta_down:0.5", "cap_eta_down_steps:300000", "initial_cap:0.0"),
        retired="its cap_eta_down_steps was an argument of the package before issue 27, removed since",
    ),
    Arm("eta_1_lin_lr_ep_10", "cap step η 1, linear lr decay, 10 epochs", _BET_EP10),
    Arm("eta_1_lin_lr_3e-3", "cap step η 1, linear lr decay from 3e-3", ("cap_eta:1.0", "learning_rate:'lin_3e-3'")),
    Arm(
        "eta_1_lin_lr_ep_10_clip_0.3",
        "cap step η 1, linear lr decay, 10 epochs, clip range 0.3",
        (*_BET_EP10, "clip_range:0.3"),
    ),
    Arm("eta_1_lin_lr_ep_10_lambda_1", "cap step η 1, linear lr decay, 10 epochs, GAE λ 1", (*_BET_EP10, "gae_lambda:1.0")),
    Arm(
        "eta_0.5_down_1_lin_lr_ep_10",
        "cap step η 0.5 up and 1 down, linear lr decay, 10 epochs",
        ("cap_eta:0.5", "cap_eta_down:1.0", *_BET_TRAINING),
    ),
    Arm(
        "eta_1_lin_cap_lin_lr_ep_10",
        "cap step η 1 decayed linearly to 0, linear lr decay, 10 epochs",
        (*_BET_TRAINING, "cap_eta:'lin_1.0'"),
    ),
    Arm(
        "eta_1_lin_lr_ep_10_rollout_adv",
        "cap step η 1, linear lr decay, 10 epochs, advantages standardised over the rollout",
        (*_BET_EP10, options(advantage_normalization="rollout")),
    ),
    Arm(
        "oracle_cap_0.88",
        "cap held at p = 0.88's optimal VaR (diagnosis), linear lr decay, 10 epochs",
        ("cap_eta:1e-12", "initial_cap:34.2734375", *_BET_TRAINING),
    ),
    Arm(
        "eta_1_lin_lr_ep_10_10k",
        "cap step η 1, linear lr decay, 10 epochs, 10,000 steps per update",
        (*_BET_EP10, "n_steps:1000"),
    ),
    Arm(
        "eta_1_lin_lr_ep_10_20k",
        "cap step η 1, linear lr decay, 10 epochs, 20,000 steps per update",
        (*_BET_EP10, "n_steps:2000"),
    ),
    Arm(
        "eta_1_lin_lr_2e-3_ep_10_20k",
        "cap step η 1, linear lr decay from 2e-3, 10 epochs, 20,000 steps per update",
        ("cap_eta:1.0", "learning_rate:'lin_2e-3'", "n_epochs:10", "n_steps:2000"),
    ),
    Arm(
        "eta_1_lin_lr_ep_20_20k",
        "cap step η 1, linear lr decay, 20 epochs, 20,000 steps per update",
        ("cap_eta:1.0", "learning_rate:'lin_1e-3'", "n_epochs:20", "n_steps:2000"),
    ),
    Arm(
        "eta_1_lin_lr_ep_10_lambda_0.8", "cap step η 1, linear lr decay, 10 epochs, GAE λ 0.8", (*_BET_EP10, "gae_lambda:0.8")
    ),
    Arm(
        "eta_1_lin_lr_ep_10_lambda_0.5", "cap step η 1, linear lr decay, 10 epochs, GAE λ 0.5", (*_BET_EP10, "gae_lambda:0.5")
    ),
    Arm(
        "eta_1_lin_lr_ep_10_5k_20k",
        "cap step η 1, linear lr decay, 10 epochs, 5,000 steps per update to 500k, then 20,000",
        (*_BET_EP10, "n_steps_schedule:{500000:2000}"),
        retired=_N_STEPS_SCHEDULE,
    ),
    Arm(
        "eta_1_lin_lr_ep_10_5k_20k_100k",
        "cap step η 1, linear lr decay, 10 epochs, 5,000 steps per update to 100k, then 20,000",
        (*_BET_EP10, "n_steps_schedule:{100000:2000}"),
        retired=_N_STEPS_SCHEDULE,
    ),
    Arm(
        "eta_1_lin_lr_ep_10_20k_2m",
        "cap step η 1, linear lr decay, 10 epochs, 20,000 steps per update, 2M steps (diagnosis)",
        (*_BET_EP10, "n_steps:2000", "n_timesteps:2000000"),
    ),
    Arm(
        "eta_1_lin_lr_ep_10_20k_sharpen_0.01",
        "cap step η 1, linear lr decay, 10 epochs, 20,000 steps per update, entropy coefficient -0.01 from 400k",
        (*_BET_EP10, "n_steps:2000", schedule({400000: -0.01})),
    ),
    Arm(
        "eta_1_lin_lr_ep_10_20k_sharpen_0.03",
        "cap step η 1, linear lr decay, 10 epochs, 20,000 steps per update, entropy coefficient -0.03 from 400k",
        (*_BET_EP10, "n_steps:2000", schedule({400000: -0.03})),
    ),
    Arm(
        "eta_1_lin_lr_ep_10_scale",
        "cap step η 1, linear lr decay, 10 epochs, rewards / 256",
        (*_BET_EP10, options(reward_scale=0.00390625)),
    ),
    Arm(
        "eta_1_lin_lr_ep_20",
        "cap step η 1, linear lr decay, 20 epochs",
        ("cap_eta:1.0", "learning_rate:'lin_1e-3'", "n_epochs:20"),
    ),
    Arm("lin_lr_ep_10", "linear lr decay, 10 epochs", _BET_TRAINING),
    Arm(
        "lin_lr_ep_10_20k_sharpen_0.03",
        "linear lr decay, 10 epochs, 20,000 steps per update, entropy coefficient -0.03 from 400k",
        (*_BET_TRAINING, "n_steps:2000", schedule({400000: -0.03})),
    ),
    Arm(
        "rfk_ic_0_down_0.5_ep_10",
        "reference_floor_kl, η 1 up and 0.5 down, initial cap 0, 10 epochs",
        (*_MAZE_ROW, "n_epochs:10"),
    ),
    Arm("rfk_lin_lr", "reference_floor_kl, linear lr decay", (*_RFK, "learning_rate:'lin_1e-3'")),
)
