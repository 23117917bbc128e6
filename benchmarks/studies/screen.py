"""Screens: candidate settings ("arms") of a row, on selection seeds (below 1000), before a row is frozen.

An arm is data (:class:`benchmarks.studies.arms.Arm`): a name, one line of purpose, the RL Zoo ``-params`` it adds
to the row it modifies (``row``), and optionally a first stage under another algorithm (``warm_start``).
Each arm's runs are ordinary ``benchmarks.runner.grid`` runs under ``benchmarks/screen/<arm>/`` (not committed); the
per-run results go to ``results/screens.csv`` and the per-update curves to ``results/screen_curves.csv``, so the
record of what was tried, and on which seeds, is committed beside the blocks (``benchmarks/evaluation.md``).

Commands::

    python -m benchmarks.studies.screen run ff_eps --seeds 300 301 302      # resumable, one run per core
    python -m benchmarks.studies.screen collect      # results/screens.csv, screen_curves.csv, screens.md
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pandas as pd

from benchmarks.analysis.logs import discover, sb3_log_rows
from benchmarks.analysis.stats import ENV_ALPHA
from benchmarks.analysis.summary import collect as collect_runs
from benchmarks.analysis.summary import over_seeds, seed_ranges
from benchmarks.evaluation.collect import EXACT_COLUMNS, exact_columns
from benchmarks.evaluation.rows import EXACT_ENVS, FIRST_BLOCK, ROWS, EvalRow
from benchmarks.paths import RESULTS_DIR, SCREEN_DIR
from benchmarks.runner.run import is_done, run_one
from benchmarks.studies.arms import Arm, WarmStart, by_name

__all__ = ["ARMS", "collect", "main", "screens_markdown"]

_NET = "net_arch=dict(pi=[256, 256], vf=[256, 256]), activation_fn=nn.ReLU, ortho_init=False"
#: The reference code's PPO update on the discrete maze rows (their training options, with its permutation minibatches).
_FAITHFUL_OPTIONS = {"reward_scale": 0.00390625, "advantage_normalization": "rollout", "advantage_std_floor": 1.0,
                     "recompute_advantages": True, "value_loss": "huber", "minibatch_sampling": "permutation"}  # fmt: skip
_REFERENCE_PPO = ("cap_eta:0.2", "target_kl:None")
#: The reference code's PPO update on a row trained with SB3's (rewards / 256, advantages standardised per rollout and
#: recomputed per epoch, smooth-L1 value loss with weight 1).
_REFERENCE_UPDATE = ("vf_coef:1.0", "training_options:" + repr({
    "reward_scale": 0.00390625, "advantage_normalization": "rollout", "recompute_advantages": True, "value_loss": "huber",
}))  # fmt: skip
#: The rows' network with PyTorch's default init (the reference code's; SB3 initialises orthogonally).
_REFERENCE_NET = f"policy_kwargs:'dict({_NET}, optimizer_kwargs=dict(fused=True))'"
#: The masked continuous maze's row put back to the paper's settings (eta 0.2 from the minimum cap, no KL stop, no
#: entropy schedule, permutation minibatches, no std floor) with the reference code's update.
_PAPER_MAZE_ROW = ("cap_eta:0.2", "cap_eta_down:None", "initial_cap:None", "target_kl:None", "callback:None",
                   *_REFERENCE_UPDATE)  # fmt: skip
#: The betting rows' callbacks with the exact CVaR of the current policy logged at every update
#: (``sb3_cvar.callbacks.ExactCVaRCallback``: no sampling error, ~2% of an update's CPU), the entropy coefficient set
#: to ``sharpen`` at env step ``at`` (the rows' own: -0.03 from 400k).
def _betting_callbacks(at: int = 400_000, sharpen: float = -0.03, explore: float | None = None,
                       later: dict[int, float] | None = None) -> str:  # fmt: skip
    steps = {at: sharpen} if explore is None else {0: explore, at: sharpen}  # ``explore``: the coefficient before
    steps |= later or {}  # ``later``: further steps of the schedule
    exact = {"sb3_cvar.callbacks.ExactCVaRCallback": {"every": 1, "capped_optimum": True}}
    return f"callback:{[_entropy_schedule(steps), exact]!r}"


def _entropy_schedule(steps: dict[int, float]) -> dict:
    """The ``callback:`` entry of ``sb3_cvar.callbacks.EntropyCoefficientSchedule`` with ``{env step: coefficient}``."""
    return {"sb3_cvar.callbacks.EntropyCoefficientSchedule": {"schedule": steps}}


def _entropy_until(steps: int) -> str:
    """The ``callback:`` item that sets the entropy coefficient back to the rows' 1e-5 at env step ``steps``."""
    return f"callback:{[_entropy_schedule({steps: 1e-05})]!r}"


#: The learning rate decayed linearly from 1e-3 to 0 (RL Zoo's ``lin_`` schedule).
_LR_LINEAR = ("learning_rate:'lin_1e-3'",)


def _faithful(**changes: object) -> str:
    """The ``training_options:`` item of the reference code's update on the discrete maze rows, with changes."""
    return f"training_options:{ {**_FAITHFUL_OPTIONS, **changes}!r}"


def _adam(eps: str, extra: str = "", ortho: bool = False) -> str:
    net = _NET.removesuffix(", ortho_init=False") if ortho else _NET
    return f"policy_kwargs:'dict({net}, optimizer_kwargs=dict(fused=True, eps={eps}{extra}))'"


#: Arms screened so far (the fourteenth session's, on the discrete maze; findings in ``benchmarks/study_findings.md``).
ARMS: dict[str, Arm] = by_name(*(
    Arm(name + suffix, purpose, params, row=row)
    for suffix, row in (("", "discrete_maze_masked"), ("_nomask", "discrete_maze"))
    for name, purpose, params in (
        ("faithful", "the reference code's training: paper's eta, no KL stop, permutation minibatches, its 1e-4 "
         "(/256) std clamp", (*_REFERENCE_PPO, _faithful(advantage_std_floor=0.0256))),
        ("faithful_floor", "faithful, with the row's advantage std floor of 1 (raw units)",
         (*_REFERENCE_PPO, _faithful())),
        ("ff_eps", "faithful_floor with Adam eps 1e-5 (SB3's PPO default, lost when a row sets optimizer_kwargs)",
         (*_REFERENCE_PPO, _adam("1e-5"), _faithful())),
        ("ff_eps4", "faithful_floor with Adam eps 1e-4", (*_REFERENCE_PPO, _adam("1e-4"), _faithful())),
        ("ff_ams", "ff_eps with AMSGrad: Adam's second moment never decays, so no full step after a quiet spell",
         (*_REFERENCE_PPO, _adam("1e-5", ", amsgrad=True"), _faithful())),
    )
), *(
    # The fifteenth session's: the unmasked maze's block-1000 failures commit to the guard route by ~10k steps, while
    # the cap climbs from -90 to -45 in ~6 updates; the other rows' late losses, as the discrete maze's before eps.
    Arm("eta_0.05_nomask", "the paper's eta / 4: the cap stays low (no route preferred) while both "
        "routes are learnt", ("cap_eta:0.05",), row="discrete_maze"),
    Arm("lr_3e-4_nomask", "learning rate 3e-4 (SB3's PPO default): slower commitment to the first "
        "route found", ("learning_rate:0.0003",), row="discrete_maze"),
    # Also the fifteenth session's: the row's failed runs on seeds 310-319 end on the guard route (an early commitment).
    Arm("ent_0.01_nomask", "an entropy bonus of 0.01 (the row's 1e-5): keeps the 14-step route "
        "sampled while the cap is still low", ("ent_coef:0.01",), row="discrete_maze"),
    Arm("ent_0.01_to_50k_nomask", "ent_0.01_nomask for the first half of training, then the row's "
        "1e-5", ("ent_coef:0.01", _entropy_until(50_000)), row="discrete_maze"),
    # The sixteenth session's: twice the episodes per update (the same 100k steps, half the updates); stopped after
    # seeds 320-324 in the seventeenth (study_findings.md).
    Arm("n_envs_8_nomask", "8 env copies (the row's 4): each update's VaR and gradient over twice the "
        "episodes while both routes are still sampled", ("n_envs:8",), row="discrete_maze"),
    Arm("eps_lunar", "Adam eps 1e-5 (SB3's PPO default, lost when a row sets optimizer_kwargs)",
        (_adam("1e-5", ortho=True),), row="lunar_lander"),
    Arm("eps_maze_reference", "Adam eps 1e-5 (as eps_lunar)", (_adam("1e-5"),), row="maze_reference_guard_masked"),
    # The sixteenth session's (issue 28), CVaR-PPO on Lunar Lander. epochs_5's premise was wrong (the reference code
    # collects frames_per_batch / alpha frames and makes one pass over the selected ones, as SB3's one epoch): stopped
    # after one seed.
    Arm("epochs_5_lunar_cvar_ppo", "5 epochs (5 passes over the selected transitions)",
        ("n_epochs:5",), row="lunar_lander_cvar_ppo"),
    Arm("reference_training_lunar_cvar_ppo", "the reference code's PPO update: rewards / 256, "
        "advantages standardised over the whole rollout before the selection, Huber value loss with weight 1",
        _REFERENCE_UPDATE, row="lunar_lander_cvar_ppo"),
    Arm("reference_training_lunar", "Return Capping with the reference code's PPO update (as "
        "reference_training_lunar_cvar_ppo): against the late losses of a good policy", _REFERENCE_UPDATE, row="lunar_lander"),
    # The seventeenth session's: a good policy's late collapses start from one bad batch, and the cap's drop to the
    # minimum cap then gives one very large update (approx_kl up to 0.87); smaller late steps, RL Zoo's own way.
    Arm("lr_linear_lunar", "learning rate 1e-3 decayed linearly to 0 (RL Zoo's lin_1e-3): small "
        "steps late, when a good policy collapses", _LR_LINEAR, row="lunar_lander"),
    Arm("lr_linear_maze_reference", "lr_linear_lunar's change on the continuous maze "
        "(reference guard): against its late loss of the guard-avoiding route", _LR_LINEAR, row="maze_reference_guard_masked"),
    # The eighteenth session's: both guards share the YAML row CappedGuardedMaze-v0, so a change for one is a change
    # for both; this arm checks the paper guard under it before the shared row can take it.
    Arm("lr_linear_maze_paper", "lr_linear_maze_reference's change at the paper's guard: "
        "the shared YAML row takes it only if this guard does not lose by it", _LR_LINEAR, row="maze_paper_guard_masked"),
    # The twenty-first session's: a cap step not tried on the unmasked discrete maze since its row took Adam eps 1e-5
    # (eta 1 had one of 2 seeds collapse to -100 under PyTorch's 1e-8, like the late losses that eps fixed).
    Arm("eta_1_nomask", "cap_eta 1 (the row's 0.2; the continuous maze rows' step): the cap is each "
        "batch's own VaR, as the guard-route commitment on the continuous maze's paper guard went with it",
        ("cap_eta:1.0",), row="discrete_maze"),
    # Also the twenty-first session's: on the paper guard, the higher the cap is held early (the minimum-cap blocks:
    # -3.7 0/6, -54 3/6, -151 7/10 guard-avoiding), the more runs commit to the guard route; the row's cap starts at 0.
    Arm("cap_from_min_paper", "the cap starts at the minimum cap (-151) and moves by eta 1 "
        "both ways (the row starts it at 0 and steps down by halves): a low cap while the routes are being learnt",
        ("initial_cap:None", "cap_eta_down:None"), row="maze_paper_guard_masked"),
    # Also the twenty-first session's: CVaR-PPO's unmasked selection runs never sat on the guard route (their batch CVaR
    # went from the -100 of timeouts straight to the safe route's -4), where Return Capping's commit by ~20k steps.
    Arm("cvar_ppo_50k_nomask", "the row's first 50k steps trained by CVaR-PPO (its row, with this "
        "row's policy_kwargs), then Return Capping for the other 50k", (),
        warm_start=WarmStart("cvar_ppo", 50_000, (_adam("1e-5"),)), row="discrete_maze"),
    Arm("cvar_ppo_400k_paper", "cvar_ppo_50k_nomask's pipeline on the paper guard: masked "
        "CVaR-PPO (its row) for the first 400k steps, then the row for the other 600k", (),
        warm_start=WarmStart("maskable_cvar_ppo", 400_000), row="maze_paper_guard_masked"),
    # The twenty-second session's: the same pipeline on the reference guard (both guards share the two YAML rows).
    Arm("cvar_ppo_400k_reference", "cvar_ppo_400k_paper's pipeline on the reference "
        "guard: masked CVaR-PPO for the first 400k steps, then the row for the other 600k", (),
        warm_start=WarmStart("maskable_cvar_ppo", 400_000), row="maze_reference_guard_masked"),
    # The twenty-third session's (issue 41): the paper's own setting (unmasked, from scratch). At the same row the
    # paper's code reaches the guard-avoiding route with its cap near -4 and a batch CVaR near -7 (benchmarks/anchor.py,
    # results/anchor.md), where ours settles noisier (cap -9 to -13) or drifts onto the guard route late: the training
    # update is the first suspect, not the method.
    Arm("reference_update_maze_unmasked", "the reference code's PPO update (rewards / 256, "
        "advantages standardised over the rollout and recomputed every epoch, Huber value loss with weight 1) and "
        "PyTorch's default init, on the paper's own row",
        (*_REFERENCE_UPDATE, _REFERENCE_NET), row="maze_paper_guard"),
    Arm("eps_maze_unmasked", "Adam eps 1e-5 (SB3's PPO default, lost when a row sets "
        "optimizer_kwargs), on the paper's own row", (_adam("1e-5", ortho=True),), row="maze_paper_guard"),
    # The twenty-fourth session's: the same update at the reference code's own guard, and on the masked row started
    # again from the paper's settings (its seven additions removed: eta 1 from a cap of 0 with half steps down, KL early
    # stopping, the late entropy penalty, minibatches with replacement, the advantage std floor).
    Arm("reference_update_reference_unmasked", "reference_update_maze_unmasked at the "
        "reference code's own guard (its defaults: present w.p. 0.05, cost 64, first 32 steps penalised)",
        (*_REFERENCE_UPDATE, _REFERENCE_NET), row="maze_reference_guard"),
    Arm("reference_update_maze_masked", "the masked row started again from the paper's "
        "settings with reference_update_maze_unmasked's update: the unmasked candidate, masked", _PAPER_MAZE_ROW,
        row="maze_paper_guard_masked"),
    # The twenty-sixth session's: every miss of the reference guard's blocks (unmasked 5/10, masked 7/10) is the -32
    # plateau, where more than alpha of the episodes time out at -32, the cap sits there and the CVaR itself is flat. A
    # cap that started above every return took the old masked row out of it on 6/6 seeds (nineteenth session,
    # rfk_eta_0.5_ic_16); on the paper guard a high early cap went with the guard route under SB3's update. Both
    # guards share the unmasked row, so both are screened. Reference guard 6/6, paper guard 4/4 guard-avoiding
    # (study_findings.md).
    *(Arm(f"ic_16_{guard}", "the cap starting at 16, above every return (the row's at the minimum cap -151), "
          "coming down by the row's eta 0.2: the policy learns to reach the goal before the cap reaches the plateau",
          ("initial_cap:16.0",), row=row) for guard, row in (("reference", "maze_reference_guard"),
                                                            ("paper", "maze_paper_guard"))),
    # The twenty-seventh session's: the unmasked row took the cap from 16 (its blocks 2000); the masked row is the same
    # row with the grid's action masks, and its reference-guard block 2000 misses (7/10) on the same -32 plateau. The
    # rule: the masked row takes the cap from 16 if seeds 0-2 of both guards are guard-avoiding (>= -20) and none of the
    # six is on the plateau; otherwise it stays as frozen.
    *(Arm(f"ic_16_{guard}_masked", "the masked row with the cap starting at 16, above every return, as the unmasked row",
          ("initial_cap:16.0",), row=row) for guard, row in (("reference", "maze_reference_guard_masked"),
                                                             ("paper", "maze_paper_guard_masked"))),
    # The twenty-seventh session's, for the next: the unmasked row with the cap from 16 had 10/10 on the reference
    # guard's block 2000 and 8/10 on the paper guard's, whose two misses were late falls (batch CVaR -99 and -94 near
    # 880k steps after 400k-600k steps at -5 to -8); every row of this maze has late dips. Adam's eps 1e-5 (SB3's PPO
    # default, lost when a row sets optimizer_kwargs) removed the discrete maze's late losses. The rule: the shared row
    # takes it (blocks 3000 for both guards) if seeds 10-19 of both guards give at least 19 of 20 guard-avoiding runs
    # and a mean of at least -8 on each guard; it stops once either is out of reach.
    # The twenty-eighth session's result (study_findings.md): seeds 10-19, 20/20 guard-avoiding, means -6.75 (paper
    # guard) and -8.02 (reference guard): the rule misses by 0.02 and the row stays as frozen. Then, written before
    # their runs, a control on the same seeds: the row as frozen (the ic_16_* arms, which are that row now) on seeds
    # 10-19. The shared row takes eps 1e-5 if, on those seeds, eps_ic_16_* has at least as many guard-avoiding runs
    # as ic_16_* and a higher mean on each guard (then blocks 3000 for both guards). The control ran seeds 10-17 with
    # the row before eps (18-19 started after the row took eps, were removed; the rule was decided without them, see
    # study_findings.md): eps 1e-5 is in the row, so ic_16_* is now that row with eps.
    *(Arm(f"eps_ic_16_{guard}", "the row (cap from 16) with Adam eps 1e-5: against its late falls", (_adam("1e-5"),),
          row=row) for guard, row in (("reference", "maze_reference_guard"), ("paper", "maze_paper_guard"))),
    # The twenty-eighth session's: the vehicle's one miss on its block 1000 (seed 1004) sat at -238 from the first
    # update to the last: more than alpha of its episodes time out, the cap follows their VaR and the CVaR is flat,
    # the maze's plateau, which the cap from above every return removed there. Its other runs leave the timeouts after
    # 8-16 updates; the cap from 80 (the goal reward, above every return) coming down by 0.2 stays above the timeouts'
    # returns for about 12 updates (the row's eta 0.6 up). The rule: the row takes it if seeds 10-19 all reach >= 26.0
    # (its block's threshold) and none sits at the timeouts; it stops at the first miss.
    Arm("ic_80_vehicle", "the cap starting at 80, above every return, coming down by 0.2 (the row's: from the minimum "
        "cap -256, eta 0.6 both ways): the policy reaches the goal before the cap is at the timeouts' returns",
        ("initial_cap:80.0", "cap_eta_down:0.2"), row="vehicle_masked"),
    # The twenty-ninth session's: the masked row (cap from 16) met the count on its block 3000 (9/10) and missed the
    # mean (-11.66 against -8); the unmasked row took Adam eps 1e-5 (SB3's PPO default) on seeds 10-19 (20/20, -6.75
    # and -8.02, against -8.64 and -10.33 without it). The masked row has not been screened with it. The rule, written
    # before its runs: the masked row takes eps 1e-5 (then block 4000 for both masked guards, which share the row) if
    # the paper guard's seeds 10-19 give at least 9 of 10 guard-avoiding runs and a mean of at least -8 (the block's
    # target); it stops once either is out of reach (no return on this maze is above -4).
    Arm("eps_ic_16_paper_masked", "the masked row (cap from 16) with Adam eps 1e-5, as the unmasked row took it",
        (_adam("1e-5"),), row="maze_paper_guard_masked"),
    # The twenty-ninth session's: the first CVaR-PPO phase built into CappedPPO (cvar_ppo_steps), the one-command form
    # of cvar_ppo_50k_nomask's pipeline (10/10 on seeds 340-349; as a two-row pipeline 8/10 on its block 2000), on
    # the unmasked discrete maze's row (6/10 on block 1000): its first 50k of 100k steps train on the worst-alpha
    # episodes' transitions with raw rewards and the cap held at the minimum cap, then Return Capping. Not the
    # pipeline: one model, this row's rollouts (1,000 steps, not CVaR-PPO's 5,000) and no KL stop in the phase. The
    # rule, written before its runs: the row takes it (then its next block) if at least 9 of seeds 350-359 end within
    # 10% of -4; it stops once 9/10 is out of reach.
    Arm("cvar_ppo_phase_50k_nomask", "the row with its first 50k steps a CVaR-PPO phase (cvar_ppo_steps 50000)",
        ("cvar_ppo_steps:50000",), row="discrete_maze"),
    # The thirty-second session's: the exact ascent (diagnoses.maze_exact_pg, the rows' network, the cap from -90)
    # reaches -4 with an entropy bonus of beta 0.1 (raw return units per nat and step) in its first 20 of 100 updates
    # and none after; without a bonus it commits to the guard route (7/7), with one throughout it ends on a wandering
    # safe route (-81 at beta 0.1, timeouts at 1). The row's policy loss is on advantages standardised over the rollout,
    # so a coefficient c weighs as beta = c * (the advantages' raw std, a few units early on): two coefficients for the
    # first 20k of the 100k steps (the 20 updates), then the row's 1e-5 (ent_0.01_to_50k_nomask, 5/10 on seeds
    # 310-319, held a weaker bonus for longer). The rule, written before their runs: on seeds 360-369 the row takes the
    # arm with more runs within 10% of -4 if it has at least 9 (a tie: the smaller coefficient), then block 2000 of
    # discrete_maze; each arm stops once 9/10 is out of reach.
    *(Arm(f"ent_{coef}_to_20k_nomask", f"an entropy bonus of {coef} for the first 20k steps (20 updates), then the "
          "row's 1e-5: the exact ascent's annealed bonus", (f"ent_coef:{coef}", _entropy_until(20_000)), row="discrete_maze")
      for coef in ("0.03", "0.1")),
    # Also the thirty-second session's, after both stopped (0/2 each): in the exact ascent a bonus on only the first 6
    # steps (one that does not pay for longer episodes) at beta 0.1 lets the network leave the guard route while the
    # cap climbs from -38 to -16, with the bonus still on (maze_exact_pg.md). In the sampled runs the cap was still
    # at -43 to -47 when the 20k-step bonus ended. The bonus until 50k (half of training, as ent_0.01_to_50k_nomask,
    # 5/10, with a tenth of the coefficient). The rule, written before its runs: on seeds 370-379 the row takes it if
    # at least 9 end within 10% of -4 (then block 2000 of discrete_maze); it stops once 9/10 is out of reach.
    Arm("ent_0.1_to_50k_nomask", "an entropy bonus of 0.1 for the first 50k steps, then the row's 1e-5: the bonus "
        "still on while the cap climbs past the guard route's VaR", ("ent_coef:0.1", _entropy_until(50_000)),
        row="discrete_maze"),
    # The thirty-third session's (issue 41): the unmasked row (cap from 16, Adam eps 1e-5) is 10/10 on both guards'
    # blocks 3000 and misses the reference guard's mean by 0.10 (-8.10; -8.02 on seeds 10-19). Its guard-avoiding runs
    # reach -6 to -9 by 300k steps and then drift by several units (block 3000: seed 3002 from -5.8 to -12.0, 3004
    # from -7.6 to -11.6) at the constant 1e-3: RL Zoo's lin_1e-3, as the betting rows and lr_linear_maze_reference
    # (the masked row before its restart: its eight guard-avoiding runs at -6.45). Both guards share the YAML row. The
    # rule, written before its runs: the shared row takes it (then blocks 4000 of maze_reference_guard and
    # maze_paper_guard) if seeds 20-25 of the reference guard are all guard-avoiding with a mean of at least -7.0; it
    # stops once that is out of reach (no return on this maze is above -4).
    Arm("lr_linear_ic_16_reference", "the unmasked row with its learning rate decayed linearly from 1e-3 to 0: "
        "against the guard-avoiding runs' late drift", _LR_LINEAR, row="maze_reference_guard"),
    # Also the thirty-third session's, for the next (written, not run): the same decay on the masked row (its block
    # 3000: 9/10, mean -11.66 against -8; its guard-avoiding runs at -6 to -12). The rule, written before its runs: the
    # masked row takes it (then blocks of both masked guards, which share the row) if the paper guard's seeds 20-29
    # give at least 9 of 10 guard-avoiding runs and a mean of at least -8; it stops once either is out of reach.
    Arm("lr_linear_ic_16_paper_masked", "the masked row with its learning rate decayed linearly from 1e-3 to 0, as "
        "the unmasked row took it", _LR_LINEAR, row="maze_paper_guard_masked"),
    # The thirty-fourth session's (issue 41; not run: blocks 4000 took lin_1e-3 out of the unmasked row, so the masked
    # row has no reason to take it). The unmasked discrete maze: the two-row pipeline cvar_ppo_50k_nomask (CVaR-PPO's
    # row for 50k steps, then this row) is 10/10 on seeds 340-349, the same phase inside one model
    # (cvar_ppo_phase_50k_nomask) 2/5. The pipeline's first stage differs from the phase in its rollouts (5,000 steps
    # per update, not 1,000: at alpha 0.2 the worst fifth of ~50 episodes, not of ~10, most of them timeouts early on)
    # and its KL stop (0.02). Both arms carry the phase with the pipeline's rollouts for the whole run (a rollout size
    # cannot change mid-run); the first adds its KL stop. The rule, written before their runs: on seeds 380-389 an
    # arm passes if at least 9 end within 10% of -4; the row takes the passing arm with fewer changes (the second if
    # both pass), then block 2000 of discrete_maze. An arm stops once 9/10 is out of reach.
    Arm("cvar_ppo_phase_50k_5k_kl_nomask", "cvar_ppo_phase_50k_nomask with CVaR-PPO's rollouts (4 x 1250 = 5,000 steps "
        "per update) and KL stop 0.02 for the whole run: the two-row pipeline's first stage inside one model",
        ("cvar_ppo_steps:50000", "n_steps:1250", "target_kl:0.02"), row="discrete_maze"),
    Arm("cvar_ppo_phase_50k_5k_nomask", "cvar_ppo_phase_50k_5k_kl_nomask without the KL stop: the rollout size alone",
        ("cvar_ppo_steps:50000", "n_steps:1250"), row="discrete_maze"),
    # Also the thirty-fourth session's, for the next (written, not run; issue 41): the unmasked continuous-maze row's
    # blocks disagree on its learning rate. At the constant 1e-3 (blocks 3000, 5000) the guard-avoiding runs drift
    # late by several units at the reference guard (e.g. -7 at 800k to -14 at 1M steps) and the runs that start on the
    # guard route (batch CVaR about -72 for 20-60 updates) leave it by 300k-650k steps; decayed linearly from the start
    # (block 4000) the ends are tighter but three paper-guard runs never left that route (the rate 0.5e-3 to 0.8e-3
    # while they were on it). Held at 1e-3 for the first 60%, then linear to 0 (lin_1e-3_after_0.6): the escape at
    # the full rate, the decay for the end. The rule, written before its runs: the shared row takes it (then blocks
    # of both guards) if on seeds 30-35 of each guard all twelve runs are guard-avoiding and each guard's mean is at
    # least -7.0; it stops at the first run below -20.
    *(Arm(f"lr_hold_0.6_ic_16_{guard}", "the unmasked row with its learning rate held at 1e-3 for 60% of training, "
          "then decayed linearly to 0: the early escape at the full rate, against the late drift",
          ("learning_rate:'lin_1e-3_after_0.6'",), row=row)
      for guard, row in (("reference", "maze_reference_guard"), ("paper", "maze_paper_guard"))),
), *(
    # The twenty-fifth session's, issue 44 (the betting rows at 90% of the exact optimum): the rows' policy network
    # can hold the CVaR-optimal policy (results/betting_capacity.md), so the gap is in what training finds
    # (results/betting_gap.md, betting_exact_pg.md). Minibatches of 50 give 4,000 gradient steps per update (~60% of
    # the row's CPU); 500 give the same epochs on a tenth of the steps, each on ten times the samples, and free CPU for
    # more episodes.
    Arm(f"{name}{suffix}", purpose, (*params, _betting_callbacks(*schedule)), row=row)
    for suffix, row in (("_betting", "betting"), ("_betting_088", "betting_088"))
    for name, purpose, params, schedule in (
        ("current", "the row as shipped, with the exact CVaR logged at every update", (), ()),
        ("bs_500", "minibatches of 500 (the row's 50)", ("batch_size:500",), ()),
        ("bs_500_2m", "minibatches of 500 and 2M steps (the row's 1M; the same CPU): twice the episodes, the "
         "entropy penalty from 800k (at the row's 40%)", ("batch_size:500", "n_timesteps:2000000"), (800_000,)),
        ("bs_500_3m", "minibatches of 500 and 3M steps (about the row's CPU): three times the episodes, the "
         "entropy penalty from 1.2M (at the row's 40%)", ("batch_size:500", "n_timesteps:3000000"), (1_200_000,)),
        ("bs_500_explore_0.01", "minibatches of 500, an entropy bonus of 0.01 until 600k, then the row's -0.03: "
         "the exact-gradient oracle (diagnoses.betting_exact_pg) stalls without an entropy bonus and climbs with one",
         ("batch_size:500",), (600_000, -0.03, 0.01)),
        ("bs_500_sharpen_late", "minibatches of 500, the entropy coefficient -0.1 from 800k (the row's -0.03 from "
         "400k): the policy explores longer, then concentrates on its best action in the last 20%",
         ("batch_size:500",), (800_000, -0.1)),
        # The twenty-sixth session's: the betting rows are the last to train with SB3's update (the maze, vehicle and
        # discrete-maze rows carry the reference code's since it fixed the continuous maze's paper row, 0/3 -> 3/3).
        # Minibatch advantage standardisation over 50 (or 500) samples of a capped reward is noisy where the tail is
        # thin; the reference code standardises over the whole rollout. Seeds 0-2 (study_findings.md): neither arm is at
        # least the shipped row at both win probabilities (explore: 4.45 against 4.41, 21.28 against 21.36).
        ("ref_update_bs_500", "minibatches of 500 with the reference code's PPO update (rewards / 256, advantages "
         "standardised over the rollout and recomputed every epoch, Huber value loss with weight 1, PyTorch's init)",
         ("batch_size:500", *_REFERENCE_UPDATE, _REFERENCE_NET), ()),
        ("ref_update_bs_500_explore_0.01", "ref_update_bs_500 with bs_500_explore_0.01's entropy bonus of 0.01 until "
         "600k", ("batch_size:500", *_REFERENCE_UPDATE, _REFERENCE_NET), (600_000, -0.03, 0.01)),
        # The thirty-second session's: ref_update_bs_500_explore_0.01's greedy policies score more than its stochastic
        # ones (seeds 0-4: 4.76 against 4.39 at p = 0.8, 21.67 against 21.10 at p = 0.88; the p = 0.88 target, mean
        # >= 21.5 and every seed >= 20.5, is met by the greedy ones). A penalty ten times the rows' -0.03 from 800k
        # concentrates the policy on its best action while the learning rate is still a fifth of its start. The rule,
        # written before its runs (seeds 10-12, both win probabilities; for the next session's choice, not a block):
        # a candidate for the rows if its stochastic policies are within 0.1 of their greedy versions on average, and
        # at p = 0.88 its mean is >= 21.5 with every seed >= 20.5, and at p = 0.8 its mean is at least the shipped
        # row's block 1000 (4.21).
        ("ref_update_bs_500_explore_0.01_sharpen_0.3", "ref_update_bs_500_explore_0.01 with the entropy penalty "
         "0.3 from 800k: the stochastic policy made its greedy version before the end",
         ("batch_size:500", *_REFERENCE_UPDATE, _REFERENCE_NET), (600_000, -0.03, 0.01, {800_000: -0.3})),
    )
))  # fmt: skip


def run(arm: Arm, seeds: Sequence[int], workers: int = 2, screen_dir: Path | None = None) -> int:
    """
    Run an arm's seeds (skipping finished ones).

    :param arm: The arm.
    :param seeds: Selection seeds (each below 1000).
    :param workers: Parallel training processes.
    :param screen_dir: Root of the screens' runs (default: ``benchmarks/screen``).
    :return: The number of failed runs.
    :raises ValueError: For a seed of 1000 or more (those are for evaluation blocks).
    """
    if any(seed >= FIRST_BLOCK or seed < 0 for seed in seeds):
        raise ValueError(f"screens use selection seeds in [0, {FIRST_BLOCK}); got {list(seeds)}")
    root = (SCREEN_DIR if screen_dir is None else screen_dir) / arm.name
    pairs = [arm.runs(seed) for seed in seeds]
    # First stages first (a continued run needs its source's final model), each with its own params.
    first = [(source, arm.warm_start.params) for source, _ in pairs if source is not None and arm.warm_start]
    failures = 0
    for wave in (first, [(run, arm.params) for _, run in pairs]):
        todo = [(item, params) for item, params in wave if not is_done(item, root)]
        todo = [(item, params) for item, params in todo if item.start_from is None or is_done(item.start_from, root)]
        with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
            records = list(pool.map(lambda job: run_one(job[0], root, None, job[1]), todo))
        failures += sum(record.get("returncode") not in (0, None) for record in records)
    return failures


#: The exact values ``sb3_cvar.callbacks.ExactCVaRCallback`` logs at each update (its SB3 logger keys), as the
#: columns of the screens' curves.
EXACT_CURVE_COLUMNS = {"rollout/cap": "cap", "exact/cvar": "exact_cvar", "exact/cvar_greedy": "exact_cvar_greedy",
                       "exact/capped_objective": "capped_objective", "exact/capped_optimum": "capped_optimum"}  # fmt: skip


def _with_exact(
    arm_root: Path, row: EvalRow, summary: pd.DataFrame, curve: pd.DataFrame
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """
    A screen's runs on an env with a finite model, with the exact CVaR of each run's final model (stochastic and
    greedy) and best model, and its curve with the exact values the run logged at each update (an arm that carries
    ``ExactCVaRCallback``; NaN otherwise).
    """
    logs = {(run.algo, run.seed): run for run in discover(arm_root) if run.done is not None}
    alpha = ENV_ALPHA[row.env]
    values, traces = [], []
    for algo, seed in zip(summary["algo"], summary["seed"], strict=True):
        run = logs[(algo, int(seed))]
        assert run.zoo_dir is not None
        values.append(exact_columns(row.env, algo, run.zoo_dir, dict(row.env_kwargs), alpha))
        logged = pd.DataFrame(sb3_log_rows(run.root / "train.log"))
        if "exact/cvar" in logged:
            logged = logged.rename(columns=EXACT_CURVE_COLUMNS).rename(columns={"time/total_timesteps": "env_steps"})
            logged = logged.reindex(columns=["env_steps", *EXACT_CURVE_COLUMNS.values()])
            traces.append(logged.assign(env_steps=logged["env_steps"].astype(int), algo=algo, seed=int(seed)))
    summary = pd.concat([summary.reset_index(drop=True), pd.DataFrame(values)], axis=1)
    if traces:
        curve = curve.merge(pd.concat(traces, ignore_index=True), on=["algo", "seed", "env_steps"], how="left")
    return summary, curve


def collect(
    screen_dir: Path | None = None, recorded: tuple[pd.DataFrame, pd.DataFrame] | None = None
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """
    Every finished screen run: one row per run (``arm, row, env, algo, variant, seed, last10_batch_cvar, ...``) and
    the per-update curves.

    :param screen_dir: Root of the screens' runs (default: ``benchmarks/screen``).
    :param recorded: ``(screens, curves)`` committed before (``results/screens.csv``, ``screen_curves.csv``): their
        runs whose folders are not here (run on another machine) are kept; ``None``: none.
    """
    root = SCREEN_DIR if screen_dir is None else screen_dir
    summaries, curves = [], []
    for arm in ARMS.values():
        if not (root / arm.name).is_dir():
            continue
        summary, curve = collect_runs(root / arm.name)
        if summary.empty:
            continue
        row = arm.evaluation_row
        # The row's runs, and a warm-started arm's first stages (their own algorithm, told apart by ``algo``).
        algos = {row.algo} | ({arm.warm_start.algo} if arm.warm_start is not None else set())
        summary = summary[summary["algo"].isin(algos)]
        summary = summary.assign(arm=arm.name, row=arm.row, success=summary["last10_batch_cvar"] >= row.threshold,
                                 cpu_time_s=summary["env_steps"] / summary["steps_per_cpu_s"])  # fmt: skip
        curve = curve[curve["algo"].isin(algos)] if "algo" in curve.columns else curve
        if row.env in EXACT_ENVS:
            summary, curve = _with_exact(root / arm.name, row, summary, curve)
        summaries.append(summary)
        curves.append(curve.assign(arm=arm.name)[["arm", "algo", "seed", "update", "env_steps", "batch_cvar",
                                                  *[c for c in EXACT_CURVE_COLUMNS.values() if c in curve]]])  # fmt: skip
    columns = ["arm", "row", "env", "algo", "variant", "seed", "env_steps", "last10_batch_cvar", "final_batch_cvar",
               "success", *EXACT_COLUMNS, "cpu_time_s"]  # fmt: skip
    fresh = pd.concat(summaries).reindex(columns=columns) if summaries else pd.DataFrame(columns=columns)
    fresh_curves = pd.concat(curves, ignore_index=True) if curves else pd.DataFrame()
    old, old_curves = recorded if recorded is not None else (pd.DataFrame(), pd.DataFrame())
    if old.empty:
        return fresh, fresh_curves
    here = set(zip(fresh["arm"], fresh["seed"], strict=True))
    keep = [(arm, seed) not in here for arm, seed in zip(old["arm"], old["seed"], strict=True)]
    keep_curves = [(arm, seed) not in here for arm, seed in zip(old_curves["arm"], old_curves["seed"], strict=True)]
    order = {name: index for index, name in enumerate(ARMS)}  # the arms in the order they were written

    def in_order(frame: pd.DataFrame, keys: list[str]) -> pd.DataFrame:
        frame = frame.assign(_order=frame["arm"].map(order)).sort_values(["_order", *keys], kind="stable")
        return frame.drop(columns="_order").reset_index(drop=True)

    def joined(*frames: pd.DataFrame) -> pd.DataFrame:
        return pd.concat([frame for frame in frames if not frame.empty], ignore_index=True)

    summary = in_order(joined(old[keep], fresh), ["seed"])
    curves = joined(old_curves[keep_curves], fresh_curves)
    if not curves.empty:  # curves recorded before the column: the arm's row's algorithm
        row_algo = curves["arm"].map(lambda name: ARMS[name].evaluation_row.algo if name in ARMS else None)
        curves["algo"] = curves["algo"].fillna(row_algo) if "algo" in curves.columns else row_algo
        curves = curves[["arm", "algo", *[c for c in curves.columns if c not in ("arm", "algo")]]]
    return summary, in_order(curves, ["algo", "seed", "update"])


def screens_markdown(summary: pd.DataFrame) -> str:
    """
    ``results/screens.md``: every screen of every evaluation row, with its seeds, as the record of what was tried
    before a row was frozen (selection seeds; never a result).

    One table per row (in :data:`benchmarks.evaluation.rows.ROWS`'s order), one line per arm (in the order the arms
    were written): the seeds it ran, how many met the row's criterion, the mean and the per-seed values of the
    last-10-update batch CVaR, and, where the env has an exact solver, the mean exact CVaR of the final stochastic
    policies. A warm-started arm's first-stage runs (another algorithm) are left out: its line is the row's runs.

    :param summary: ``results/screens.csv`` (the output of :func:`collect`).
    :return: The Markdown text.
    """
    lines = [
        "# Every screen, by evaluation row",
        "",
        "<!-- Generated by `python -m benchmarks.studies.screen collect`; do not edit by hand. -->",
        "",
        "Selection runs (seeds below 1000): the arms screened on each row before it was frozen, each with its seeds,",
        "whether or not it was taken (the rules and verdicts: `benchmarks/study_findings.md`). The rows' results are",
        "their fresh-seed blocks (`results/evaluation.md`).",
    ]
    order = {name: index for index, name in enumerate(ARMS)}
    for name, row in ROWS.items():
        runs = summary[(summary["row"] == name) & (summary["algo"] == row.algo)] if len(summary) else summary
        if runs.empty:
            continue
        exact = row.env in EXACT_ENVS and runs["exact_cvar_final"].notna().any()
        header = "| arm | what it changes | seeds | meeting the criterion | mean | last-10 batch CVaR per seed |"
        lines += ["", f"## `{name}` ({row.env}, `{row.algo}`)", "", f"Criterion: {row.criterion}.", "",
                  header + (" exact CVaR of the final policy (mean) |" if exact else ""),
                  "|---|---|---|---|---|---|" + ("---|" if exact else "")]  # fmt: skip
        arms = sorted(runs["arm"].unique(), key=lambda arm: order.get(arm, len(order)))
        for arm in arms:
            arm_runs = runs[runs["arm"] == arm].sort_values("seed")
            line = over_seeds(arm_runs, "last10_batch_cvar", success="success")
            purpose = ARMS[arm].purpose.replace("|", "/") if arm in ARMS else "—"
            cells = [f"`{arm}`", purpose, seed_ranges(line.seeds), f"{line.successes}/{line.judged}",
                     f"{line.mean:.2f}", line.per_seed(digits=2)]  # fmt: skip
            if exact:
                cells.append(f"{arm_runs['exact_cvar_final'].mean():.2f}")
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """
    Command-line entry point (see the module docstring).

    :param argv: Arguments (``sys.argv[1:]`` when ``None``).
    """
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    run_parser = commands.add_parser("run", help="run an arm on selection seeds")
    run_parser.add_argument("arm", choices=sorted(ARMS))
    run_parser.add_argument("--seeds", nargs="+", type=int, required=True)
    run_parser.add_argument("--workers", type=int, default=2)
    commands.add_parser("collect", help="write results/screens.csv, screen_curves.csv and screens.md")
    args = parser.parse_args(argv)
    if args.command == "run":
        return 1 if run(ARMS[args.arm], args.seeds, args.workers) else 0
    paths = RESULTS_DIR / "screens.csv", RESULTS_DIR / "screen_curves.csv"
    summary, curves = collect(recorded=tuple(pd.read_csv(p) if p.is_file() else pd.DataFrame() for p in paths))
    summary.to_csv(RESULTS_DIR / "screens.csv", index=False)
    curves.to_csv(RESULTS_DIR / "screen_curves.csv", index=False, float_format="%.4f")
    (RESULTS_DIR / "screens.md").write_text(screens_markdown(summary))
    for (arm, row, algo), group in summary.groupby(["arm", "row", "algo"], sort=False):
        line = over_seeds(group, "last10_batch_cvar", success="success")
        stage = "" if algo == ROWS[row].algo else f", first stage {algo}"
        print(f"{arm} ({row}{stage}): {line.successes}/{line.n} -- {line.per_seed(digits=1)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
