"""``python -m sb3_cvar.plots``: the curves' numbers, and the PNG's content (made here, read back, no browser)."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest
import yaml

from sb3_cvar import cvar
from sb3_cvar.plots import OPTIMUM_COLOR, batch_cvar, eval_cvar, find_runs, load_run, main, plot_runs

BETTING_OPTIMUM = 6.8918  # sb3_cvar.exact, CappedBetting-v0, α = 0.2 (README table)


def write_monitor(path: Path, returns: list[float], lengths: list[int]) -> None:
    lines = ["#" + json.dumps({"t_start": 0.0, "env_id": "CappedBetting-v0"}), "r,l,t"]
    lines += [f"{r},{n},{i * 0.1:.1f}" for i, (r, n) in enumerate(zip(returns, lengths, strict=True))]
    path.write_text("\n".join(lines) + "\n")


def fake_run(root: Path, algo: str = "capped_ppo", run_id: int = 1, env_id: str = "CappedBetting-v0", **config) -> Path:
    """A zoo run folder: 2 env copies, 6 steps per copy per rollout (12 env steps per rollout), an evaluations.npz."""
    run = root / algo / f"{env_id}_{run_id}"
    (run / env_id).mkdir(parents=True)
    config = {"n_envs": 2, "n_steps": 6, "cvar_alpha": 0.2, **config}
    (run / env_id / "config.yml").write_text(yaml.dump(config))
    (run / env_id / "args.yml").write_text(yaml.dump({"env_kwargs": None}))
    rng = np.random.default_rng(run_id)
    for copy in range(2):
        returns = list(rng.uniform(-16, 30, size=40).round(3))
        write_monitor(run / f"{copy}.monitor.csv", returns, [6] * 40)  # one episode per copy per rollout
    results = rng.uniform(-16, 30, size=(4, 100))
    recorded = np.array([cvar(r, 0.2) for r in results])
    np.savez(run / "evaluations.npz", timesteps=np.array([60, 120, 180, 240]), results=results,
             ep_lengths=np.full((4, 100), 6), cvar=recorded, alpha=np.float64(0.2))  # fmt: skip
    return run


def test_batch_cvar_groups_the_episodes_of_each_rollout(tmp_path: Path) -> None:
    write_monitor(tmp_path / "0.monitor.csv", [1.0, 2.0, 3.0, 10.0], [3, 3, 6, 2])  # ends at copy steps 3, 6, 12, 14
    write_monitor(tmp_path / "1.monitor.csv", [-5.0, 7.0], [6, 8])  # ends at 6, 14
    steps, values = batch_cvar(tmp_path, 0.5, n_envs=2, n_steps=6)
    # rollout 0 (env steps 1-12): 1, 2, -5; rollout 1: 3; rollout 2: 10, 7
    assert list(steps) == [12, 24, 36]
    np.testing.assert_allclose(values, [cvar([1, 2, -5], 0.5), 3.0, 7.0])
    with pytest.raises(ValueError, match="n_steps must be a positive integer"):
        batch_cvar(tmp_path, 0.5, n_envs=2, n_steps=0)


def test_eval_cvar_reads_the_recorded_cvar_or_computes_it(tmp_path: Path) -> None:
    run = fake_run(tmp_path)
    with np.load(run / "evaluations.npz") as data:
        results, recorded = data["results"], data["cvar"]
    steps, values = eval_cvar(run, 0.2)
    assert list(steps) == [60, 120, 180, 240]
    np.testing.assert_allclose(values, recorded)
    np.testing.assert_allclose(eval_cvar(run, 0.5)[1], [cvar(r, 0.5) for r in results])  # another α: from the returns
    (run / "evaluations.npz").unlink()
    np.savez(run / "cvar_evaluations.npz", timesteps=np.array([5]), returns=results[:1], alphas=np.array([0.05, 0.2]),
             cvar=np.array([[-1.0, -2.0]]))  # fmt: skip
    assert eval_cvar(run, 0.2)[1].tolist() == [-2.0]
    (run / "cvar_evaluations.npz").unlink()
    assert eval_cvar(run, 0.2)[0].size == 0


def test_find_runs_and_alpha_from_the_row(tmp_path: Path) -> None:
    runs = [fake_run(tmp_path, run_id=i) for i in (2, 1, 10)]
    (tmp_path / "capped_ppo" / "CappedBetting-v0_x").mkdir()
    assert find_runs(tmp_path, "capped_ppo", "CappedBetting-v0") == [runs[1], runs[0], runs[2]]
    assert find_runs(tmp_path, "capped_ppo", "CappedBetting-v0", [10]) == [runs[2]]
    assert find_runs(tmp_path, "cvar_ppo", "CappedBetting-v0") == []
    curves = load_run(runs[0], "CappedBetting-v0")
    assert curves.alpha == 0.2 and curves.batch_steps.size == 40 and curves.batch_steps[-1] == 40 * 12
    ppo = fake_run(tmp_path, algo="ppo", cvar_alpha=None)
    with pytest.raises(ValueError, match=r"no cvar_alpha .*pass --alpha in \(0, 1\]"):
        load_run(ppo, "CappedBetting-v0")
    assert load_run(ppo, "CappedBetting-v0", alpha=0.2).alpha == 0.2


def optimum_row_darkness(png: Path, fig, value: float) -> tuple[float, float]:
    """Fraction of dark pixels along the PNG row where y = ``value`` lies, and along a row 30 pixels below it."""
    ax = fig.axes[0]
    image = matplotlib.image.imread(png)[:, :, :3]
    height = image.shape[0]
    (x0, _), (x1, _) = ax.transAxes.transform([(0, 0), (1, 0)])
    _, y = ax.transData.transform((0, value))
    columns = slice(int(x0) + 5, int(x1) - 5)

    def darkness(row: int) -> float:
        band = image[row - 1 : row + 2, columns].min(axis=0)  # a 3-pixel band, for rounding of the line's position
        return float(np.mean(band.max(axis=1) < 0.25))

    row = round(float(height - y))
    return darkness(row), darkness(row + 30)


def test_png_has_curves_and_the_exact_optimum_line(tmp_path: Path) -> None:
    runs = [load_run(fake_run(tmp_path, run_id=i), "CappedBetting-v0") for i in (1, 2)]
    fig = plot_runs(runs, "CappedBetting-v0")
    lines = fig.axes[0].get_lines()
    assert [line.get_gid() for line in lines].count("batch") == 2 and [line.get_gid() for line in lines].count("eval") == 2
    (optimum,) = [line for line in lines if line.get_gid() == "optimum"]
    assert optimum.get_ydata()[0] == pytest.approx(BETTING_OPTIMUM, abs=1e-4) and optimum.get_color() == OPTIMUM_COLOR
    png = tmp_path / "curve.png"
    fig.savefig(png)
    image = matplotlib.image.imread(png)
    assert image.shape[:2] == (500, 800) and png.stat().st_size > 20_000
    rgb = image[:, :, :3]
    assert np.mean(rgb.min(axis=2) < 0.95) > 0.02  # not blank: more than 2% of the pixels are not white
    assert len(np.unique((rgb * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 50  # coloured curves, text, grid
    on_line, below = optimum_row_darkness(png, fig, BETTING_OPTIMUM)
    assert on_line > 0.8 and below < 0.2, (on_line, below)


def test_no_optimum_line_where_the_exact_solver_has_none(tmp_path: Path) -> None:
    run = load_run(fake_run(tmp_path, env_id="CappedLunarLander-v0"), "CappedLunarLander-v0")
    fig = plot_runs([run], "CappedLunarLander-v0")
    assert "optimum" not in [line.get_gid() for line in fig.axes[0].get_lines()]
    png = tmp_path / "lander.png"
    fig.savefig(png)
    on_line, _ = optimum_row_darkness(png, fig, BETTING_OPTIMUM)
    assert on_line < 0.5  # no black line across the axes there (a grid line or a curve may cross it)


def test_command_line_writes_a_png_and_names_what_is_wrong(tmp_path: Path, capsys) -> None:
    fake_run(tmp_path / "logs")
    fake_run(tmp_path / "logs", algo="cvar_ppo")
    png = tmp_path / "curve.png"
    main(["-f", str(tmp_path / "logs"), "--algo", "capped_ppo", "cvar_ppo", "--env", "CappedBetting-v0", "-o", str(png)])
    assert f"wrote {png}" in capsys.readouterr().out
    image = matplotlib.image.imread(png)
    assert image.shape[:2] == (500, 800) and np.mean(image[:, :, :3].min(axis=2) < 0.95) > 0.02
    with pytest.raises(SystemExit, match=r"no run of mix_cvar_pg on CappedBetting-v0 in .*mix_cvar_pg"):
        main(["-f", str(tmp_path / "logs"), "--algo", "mix_cvar_pg", "--env", "CappedBetting-v0", "-o", str(png)])
    with pytest.raises(SystemExit):
        main(["-f", str(tmp_path / "logs"), "--algo", "capped_ppo", "--env", "CappedBetting-v0", "--alpha", "1.5"])
    assert r"--alpha must be in (0, 1], got 1.5" in capsys.readouterr().err
