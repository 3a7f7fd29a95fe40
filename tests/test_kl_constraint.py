"""The low level's KL constraint in HierarchicalSAC: off by default and then bit-identical, a target
held on a point-maze run, exact resume with the multiplier, logging, the CLI, the zoo's sampler, the plots."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch as th
from small_models import POINT, point_env, small_point_model
from stable_baselines3.common.callbacks import BaseCallback

import sb3_shiro  # noqa: F401  (registers the env ids)
from sb3_shiro.checkpoints import HierarchyCheckpointCallback, complete_checkpoints, load_checkpoint
from sb3_shiro.hsac import HierarchicalSAC

th.set_num_threads(1)


def params(model) -> dict[str, th.Tensor]:
    return {k: v.clone() for k, v in model.policy.state_dict().items() if isinstance(v, th.Tensor)}


class BatchKL:
    """Records KL(new || old) of every low-level actor update on its batch's states, measured from outside."""

    def __init__(self, model: HierarchicalSAC):
        self.kls: list[float] = []
        low = model.policy.low
        update = low.update

        def measured(batch):
            moves = low.updates_actor_next
            with th.no_grad():
                old = low.policy_stats(batch.obs)
            out = update(batch)
            if moves:
                with th.no_grad():
                    self.kls.append(float(low.kl(low.policy_stats(batch.obs), old)))
            return out

        low.update = measured


class LoggedKL(BaseCallback):
    """Every new low-level KL the model reports (``last_low_kl`` whenever ``n_kl_measurements`` grows)."""

    def __init__(self):
        super().__init__()
        self.kls: list[float] = []
        self.seen = 0

    def _on_step(self) -> bool:
        if self.model.n_kl_measurements != self.seen:
            self.seen = self.model.n_kl_measurements
            self.kls.append(self.model.last_low_kl)
        return True


# ------------------------------------------------------------------------------------------------
def test_options_off_are_bit_identical_to_the_default():
    a = small_point_model().learn(400)
    b = small_point_model(low_kl_coef=0.0, low_kl_target=None).learn(400)
    assert b.policy.low.kl_constraint is None and b.policy.low.spec == a.policy.low.spec
    pa, pb = params(a), params(b)
    assert set(pa) == set(pb) and all(th.equal(pa[k], pb[k]) for k in pa)
    assert "low_kl_multiplier" not in b.last_train_stats


@pytest.mark.slow  # over 8 s on a loaded 2-core machine
def test_target_holds_the_mean_kl_of_a_point_maze_run():
    """The criterion: over the last updates of a short run the mean KL per actor update is within 20%
    of epsilon (or below) with the target, above it without; both measured the same way, from outside."""
    target, last = 5e-6, 500
    kls = {}
    for name, kw in (("free", {}), ("target", dict(low_kl_target=target))):
        model = small_point_model(
            learning_starts=500, batch_size=64, kl_probe_size=64, policy_kwargs=dict(net_arch=[32, 32]), **kw
        )
        measured, logged = BatchKL(model), LoggedKL()
        model.learn(2000, callback=logged)
        kls[name] = np.mean(measured.kls[-last:])
        if name == "target":  # what the model logs is the KL of every actor update (the callback runs before
            # each update but the last)
            assert len(measured.kls) == model.policy.low.actor_updates == 1500 and len(logged.kls) == 1499
            assert np.allclose(logged.kls, measured.kls[:-1], rtol=1e-4, atol=1e-12)
    assert kls["target"] <= 1.2 * target < kls["free"] / 2, kls


def test_td3_low_level_logs_every_delayed_actor_update():
    model = small_point_model("hiro", low_kl_coef=50.0)
    logged = LoggedKL()
    model.learn(400, callback=logged)
    low = model.policy.low
    assert low.n_updates == 300 and len(logged.kls) + 1 == low.actor_updates == 150  # policy_delay 2
    assert model.last_train_stats["low_kl_multiplier"] == pytest.approx(50.0)
    assert 0 < model.last_train_stats["low_kl_step_scale"] < 1


@pytest.mark.slow  # over 8 s on a loaded 2-core machine
@pytest.mark.parametrize("variant, kw", [("shiro-bl-learned", dict(low_kl_target=1e-4)), ("hiro", dict(low_kl_coef=5.0))])
def test_resume_with_a_constraint_is_exact(tmp_path, variant, kw):
    """tests/test_checkpoints.py's pattern: a run stopped after its checkpoint at 200 steps and resumed from it
    ends with the uninterrupted run's parameters, multiplier and multiplier optimiser included."""
    total = 600
    a = small_point_model(variant, **kw)
    a.learn(total, callback=HierarchyCheckpointCallback(200, str(tmp_path / "a")))

    class StopAt(BaseCallback):
        def _on_step(self) -> bool:
            return self.num_timesteps < 300

    b = small_point_model(variant, **kw)
    b.learn(total, callback=[HierarchyCheckpointCallback(200, str(tmp_path / "b")), StopAt()])
    resumed = load_checkpoint(complete_checkpoints(str(tmp_path / "b"))[-1][1], point_env(seed=123), variant=variant)
    assert resumed.num_timesteps == 200 and (resumed.low_kl_coef, resumed.low_kl_target) == (
        kw.get("low_kl_coef", 0.0),
        kw.get("low_kl_target"),
    )
    resumed.learn(total - 200, reset_num_timesteps=False, callback=HierarchyCheckpointCallback(200, str(tmp_path / "b")))
    pa, pr = params(a), params(resumed)
    assert set(pa) == set(pr)
    for key in pa:
        assert th.equal(pa[key], pr[key]), f"{key} differs between the resumed and the uninterrupted run"
    ca, cr = a.policy.low.kl_constraint, resumed.policy.low.kl_constraint
    assert ca.multiplier == cr.multiplier and a.policy.low.n_updates == resumed.policy.low.n_updates
    if "low_kl_target" in kw:
        assert ca.multiplier != 1.0 and bool(cr.started)
        sa, sr = ca.optimizer.state_dict()["state"][0], cr.optimizer.state_dict()["state"][0]
        assert all(th.equal(sa[k], sr[k]) for k in sa)


def test_save_load_keeps_the_multiplier_and_its_optimiser(tmp_path):
    model = small_point_model(low_kl_target=1e-4, low_kl_multiplier_lr=3e-2).learn(300)
    model.save(tmp_path / "m.zip")
    loaded = HierarchicalSAC.load(tmp_path / "m.zip", device="cpu")
    c0, c1 = model.policy.low.kl_constraint, loaded.policy.low.kl_constraint
    assert (loaded.low_kl_target, loaded.low_kl_multiplier_lr, c1.target, c1.multiplier_lr) == (1e-4, 3e-2, 1e-4, 3e-2)
    assert c1.multiplier == c0.multiplier
    s0, s1 = c0.optimizer.state_dict(), c1.optimizer.state_dict()
    assert s1["param_groups"][0]["lr"] == 3e-2 and all(th.equal(s0["state"][0][k], s1["state"][0][k]) for k in s0["state"][0])
    # one multiplier step per low-level actor update: 300 steps after 100 learning starts made 200
    assert s1["state"][0]["step"].item() == 200 == loaded.policy.low.actor_updates
    loaded.set_env(point_env())
    loaded.learn(50, reset_num_timesteps=False)  # and it trains on, the restored optimiser stepping on
    assert loaded.num_timesteps == 350
    constraint = loaded.policy.low.kl_constraint
    assert constraint.optimizer.state_dict()["state"][0]["step"].item() == 250 == loaded.policy.low.actor_updates


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(low_kl_coef=-1.0), "kl_coef must be a non-negative"),
        (dict(low_kl_target=0.0), "kl_target must be a positive"),
        (dict(low_kl_coef=1.0, low_kl_target=1e-3), "alternatives"),
        (dict(low_kl_target=1e-3, low_kl_multiplier_lr=-1.0), "kl_multiplier_lr"),
    ],
)
def test_bad_constraint_options(kw, match):
    with pytest.raises(ValueError, match=match):
        small_point_model(**kw)


# ------------------------------------------------------------------------------------------------
def test_cli_flags_reach_the_model_and_the_run_label(tmp_path):
    from sb3_shiro.cli import main
    from sb3_shiro.plotting import find_runs

    out = tmp_path / "run"
    assert (
        main(
            [
                "train",
                "--env",
                POINT,
                "--variant",
                "shiro-bl",
                "--low-ent-coef",
                "1.0",
                "--low-kl-target",
                "1e-4",
                "--log-dir",
                str(out),
                "--timesteps",
                "150",
                "--learning-starts",
                "50",
                "--net-arch",
                "16",
                "16",
                "--eval-freq",
                "150",
                "--eval-episodes",
                "1",
                "--log-interval",
                "1",
            ]
        )
        == 0
    )
    cfg = json.loads((out / "config.json").read_text())
    assert (cfg["low_ent_coef"], cfg["low_kl_coef"], cfg["low_kl_target"]) == (1.0, 0.0, 1e-4)
    model = HierarchicalSAC.load(out / "model.zip", device="cpu")
    assert model.policy.low.kl_constraint.target == 1e-4 and model.policy.low.temperature == pytest.approx(1.0)
    with open(out / "progress.csv") as f:
        header = f.readline().strip().split(",")
    assert {"train/low_kl", "train/low_kl_probe", "train/low_kl_multiplier", "train/low_kl_step_scale"} <= set(header)
    assert [r.variant for r in find_runs([str(tmp_path)])] == ["shiro-bl, alpha_low 1.0, KL <= 0.0001"]


@pytest.mark.parametrize(
    "argv, match",
    [
        (["flat-sac", "--low-kl-coef", "1"], "--low-kl-coef is for HierarchicalSAC"),
        (["flat-sac", "--low-ent-coef", "auto"], "--low-ent-coef is for HierarchicalSAC"),
        (["train", "--low-kl-coef", "-2"], "kl_coef must be a non-negative"),
        (["train", "--low-kl-coef", "1", "--low-kl-target", "0.1"], "alternatives"),
    ],
)
def test_cli_constraint_errors(tmp_path, argv, match):
    from sb3_shiro.cli import main

    with pytest.raises(SystemExit, match=match):
        main([*argv, "--env", POINT, "--log-dir", str(tmp_path / "x")])
    assert not (tmp_path / "x").exists(), "refused before the run folder is written"


def test_cli_refuses_a_bad_temperature(capsys):
    from sb3_shiro.cli import build_parser

    with pytest.raises(SystemExit) as exit_info:
        build_parser().parse_args(["train", "--low-ent-coef", "hot"])
    assert exit_info.value.code == 2  # argparse's usage error
    assert capsys.readouterr().err.splitlines()[-2:] == [  # the error, then one hint line
        "sb3-shiro train: error: argument --low-ent-coef: expected a number, 'auto' or 'auto_<init>', got 'hot'",
        "  see: sb3-shiro train --help",
    ]
    args = build_parser().parse_args(["ablate", "--low-ent-coef", "auto_0.5", "--low-kl-coef", "2"])
    assert (args.low_ent_coef, args.low_kl_coef, args.low_kl_target) == ("auto_0.5", 2.0, None)


# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "base, tuned", [({}, None), (dict(low_kl_target=1e-4), "low_kl_target"), (dict(low_kl_coef=3.0), "low_kl_coef")]
)
def test_sampler_tunes_the_configured_constraint(base, tuned):
    optuna = pytest.importorskip("optuna")
    import sb3_shiro.zoo as bridge

    bridge._SAMPLER_CONTEXT.hyperparams = dict(variant="shiro-bl-learned", **base)
    try:
        values = []
        for seed in range(5):
            trial = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=seed)).ask()
            sampled = bridge.sample_hsac_params(trial, 2, 1, {})
            assert bridge.convert_hsac_params(trial.params).get(tuned) == sampled.get(tuned)
            values.append(sampled.get(tuned))
    finally:
        del bridge._SAMPLER_CONTEXT.hyperparams
    if tuned is None:
        assert not {"low_kl_coef", "low_kl_target"} & set(sampled)
        return
    low, high = base[tuned] / 10, base[tuned] * 10  # the README: "within 10x of its value"
    assert all(low <= v <= high for v in values) and len(set(values)) == 5
    model = HierarchicalSAC("GoalMlp", POINT, buffer_size=500, device="cpu", **{tuned: values[0]})
    constraint = model.policy.low.kl_constraint
    if tuned == "low_kl_target":  # a hard constraint on the sampled target, its multiplier learned
        assert (constraint.target, constraint.coef) == (values[0], 0.0) and constraint.log_multiplier is not None
    else:  # a soft one: the sampled coefficient is the penalty's weight
        assert (constraint.coef, constraint.multiplier, constraint.target) == (values[0], values[0], None)


def test_diagnostics_draw_kl_and_multiplier_on_log_axes(tmp_path, monkeypatch):
    import matplotlib.axes

    from sb3_shiro import plotting
    from sb3_shiro.plotting import DIAGNOSTICS, find_runs, plot_diagnostics

    keys = [k for panel in DIAGNOSTICS for k, _ in panel.columns]
    assert {"train/low_kl", "train/low_kl_multiplier"} <= set(keys)
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"env": POINT, "variant": "shiro-bl", "seed": 0, "low_kl_target": 1e-4}))
    np.savez(
        run / "evaluations.npz",
        timesteps=np.array([100]),
        successes=np.zeros((1, 2)),
        final_xy=np.zeros((1, 2, 2)),
        subgoals_xy=np.zeros((1, 2, 1, 2)),
    )
    (run / "progress.csv").write_text(
        "time/total_timesteps,train/low_kl,train/low_kl_multiplier,train/low_actor_loss\n"
        "100,1e-4,2.0,-1.0\n200,2e-5,30.0,-2.0\n"
    )
    scales = {}
    original = matplotlib.axes.Axes.set_yscale

    def record(ax, value, **kw):
        scales[ax.get_title()] = value
        return original(ax, value, **kw)

    monkeypatch.setattr(matplotlib.axes.Axes, "set_yscale", record)
    drawn = {}
    save = plotting.style.save_figure

    def keep(fig, out, name, dpi=120):
        drawn[name] = fig
        return save(fig, out, name, dpi)

    monkeypatch.setattr(plotting.style, "save_figure", keep)
    assert plot_diagnostics(find_runs([str(tmp_path)]), str(tmp_path))
    assert scales == {"low-level KL between updates": "log", "low-level KL multiplier (constrained runs)": "log"}
    # only the panels of columns the run logged: no empty panel for the temperatures or the Q loss
    titles = [ax.get_title() for ax in drawn[f"diagnostics_{POINT}.png"].axes]
    assert titles == ["low-level KL between updates", "low-level KL multiplier (constrained runs)", "low-level policy loss"]


def test_run_label_names_the_overrides():
    from sb3_shiro.plotting import run_label

    assert run_label({"variant": "hiro"}) == "hiro"
    assert run_label({"variant": "hiro", "low_kl_coef": 0.0, "low_kl_target": None}) == "hiro"
    assert run_label({"variant": "shiro-ll", "low_kl_coef": 2.5}) == "shiro-ll, KL coef 2.5"
    assert (
        run_label({"variant": "shiro-bl", "low_ent_coef": "auto_1.0", "low_kl_target": 3e-5})
        == "shiro-bl, alpha_low auto_1.0, KL <= 3e-05"
    )
    assert run_label({"variant": "hiro", "low_zero_xy": True, "low_next_subgoal": "new"}) == (
        "hiro, x, y zeroed, next subgoal new"
    )
    assert run_label({"variant": "hiro", "low_zero_xy": False, "low_next_subgoal": "transition"}) == "hiro"
