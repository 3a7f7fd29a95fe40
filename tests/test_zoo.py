"""rl-zoo3 bridge (sb3_shiro.zoo): train / enjoy / -optimize through the zoo, the shipped configs, the sampler.

Everything that imports rl_zoo3 runs in a subprocess: importing it replaces gymnasium's TimeLimit globally,
which must not leak into the other tests. Only the bridge's pure helpers are imported here.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml

if importlib.util.find_spec("rl_zoo3") is None:  # find, do not import (see above)
    pytest.skip("the zoo extra (rl_zoo3, optuna, pandas) is not installed", allow_module_level=True)
optuna = pytest.importorskip("optuna")

ROOT = Path(__file__).resolve().parents[1]
POINT = "ShiroPointMaze-v0"
TINY_YAML = f"""
{POINT}:
  n_timesteps: 400
  policy: GoalMlp
  learning_starts: 50
  buffer_size: 2000
  policy_kwargs: "dict(net_arch=[16, 16], activation_fn=nn.Tanh)"
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  callback:
    - sb3_shiro.callbacks.KLDivergenceCallback:
        interval: 5
        probe_size: 32
    - sb3_shiro.callbacks.TemperatureCallback
"""


def run(args: list[str], timeout: float = 180) -> subprocess.CompletedProcess:
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"{' '.join(args)}\n--- stdout\n{proc.stdout[-4000:]}\n--- stderr\n{proc.stderr[-4000:]}"
    return proc


def zoo(*args: str) -> subprocess.CompletedProcess:
    return run(["-m", "sb3_shiro.zoo", *args, "--num-threads", "1"])


def load_yaml(path: Path):
    with open(path) as f:
        return yaml.load(f, Loader=yaml.UnsafeLoader)  # config.yml is an OrderedDict dump, as the zoo reads it


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("zoo_train")
    conf = tmp / "tiny.yml"
    conf.write_text(TINY_YAML)
    zoo(
        "train",
        "--algo",
        "hsac",
        "--env",
        POINT,
        "-conf",
        str(conf),
        "--variant",
        "shiro-bl",
        "-f",
        str(tmp / "logs"),
        "-tb",
        str(tmp / "tb"),
        "--eval-freq",
        "200",
        "--eval-episodes",
        "2",
        "--seed",
        "0",
    )
    return tmp


# ------------------------------------------------------------------------------------------------
# train / enjoy through the bridge
def test_train_writes_model_evaluations_config_and_callback_scalars(trained):
    run_dir = trained / "logs" / "hsac" / f"{POINT}_1"
    assert (run_dir / f"{POINT}.zip").is_file() and (run_dir / "best_model.zip").is_file()
    evaluations = np.load(run_dir / "evaluations.npz")
    np.testing.assert_array_equal(evaluations["timesteps"], [200, 400])
    assert evaluations["results"].shape == (2, 2)
    config = load_yaml(run_dir / POINT / "config.yml")
    assert config["variant"] == "shiro-bl"  # --variant went through the zoo's --hyperparams
    assert config["monitor_kwargs"] == "dict(info_keywords=('is_success',))"

    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = list((trained / "tb").rglob("events.out.tfevents.*"))
    assert len(events) == 1
    acc = EventAccumulator(str(events[0]))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    expected = {
        "train/low_kl",
        "kl/low_mean",
        "train/high_ent_coef",
        "train/low_ent_coef",
        "temperature/high_target_entropy",
        "eval/success_rate",
    }
    assert expected <= tags, sorted(tags)
    assert all(np.isfinite(e.value) and e.value >= 0 for e in acc.Scalars("kl/low_mean"))


def test_enjoy_loads_the_model_and_runs_an_episode(trained):
    out = zoo(
        "enjoy", "--algo", "hsac", "--env", POINT, "-f", str(trained / "logs"), "-n", "120", "--no-render", "--deterministic"
    ).stdout
    assert "Episode Length 100" in out and "Success rate" in out, out[-2000:]


def test_sb3_shiro_plot_reads_a_zoo_run(trained, tmp_path):
    """A zoo run (SB3's evaluations.npz, ENV/args.yml and config.yml) is found and drawn by ``sb3-shiro plot``."""
    from sb3_shiro.cli import main
    from sb3_shiro.plotting import find_runs

    runs = find_runs([str(trained / "logs")])
    assert [(r.env_id, r.variant, r.seed) for r in runs] == [(POINT, "shiro-bl", 0)]
    evaluations = np.load(trained / "logs" / "hsac" / f"{POINT}_1" / "evaluations.npz")
    np.testing.assert_array_equal(runs[0].timesteps, [200, 400])
    np.testing.assert_allclose(runs[0].success_rate, evaluations["successes"].mean(axis=1))
    assert main(["plot", str(trained / "logs"), "--out", str(tmp_path)]) == 0
    assert (tmp_path / "success_rate.png").is_file()
    # SB3's EvalCallback records no positions: no maze figure without a point to draw
    assert "final_xy" not in evaluations and not (tmp_path / f"final_xy_{POINT}.png").exists()


def test_rl_zoo3_all_plots_reads_a_cli_run(tmp_path):
    """rl-zoo3's all_plots aggregates ``results`` of an ``sb3-shiro train`` run laid out as a zoo folder."""
    from sb3_shiro.cli import main

    run_dir = tmp_path / "exp" / "hsac" / f"{POINT}_1"
    main(
        [
            "train",
            "--env",
            POINT,
            "--timesteps",
            "200",
            "--learning-starts",
            "50",
            "--net-arch",
            "8",
            "--eval-freq",
            "100",
            "--eval-episodes",
            "1",
            "--status-every",
            "0",
            "--log-dir",
            str(run_dir),
        ]
    )
    script = "import sys; from rl_zoo3.plots.all_plots import all_plots; sys.argv = ['all_plots'] + sys.argv[1:]; all_plots()"
    out = tmp_path / "aggregate"
    run(
        ["-c", script, "-a", "hsac", "-e", POINT, "-f", str(tmp_path / "exp"), "--no-display", "--no-million", "-o", str(out)],
        timeout=300,
    )
    import pickle

    with open(f"{out}.pkl", "rb") as f:
        aggregated = pickle.load(f)[POINT]
    (entry,) = [v for k, v in aggregated.items() if k.startswith("HSAC")]
    ours = np.load(run_dir / "evaluations.npz")
    np.testing.assert_array_equal(entry["timesteps"], ours["timesteps"])
    np.testing.assert_allclose(entry["mean"], ours["results"].mean(axis=1))


def test_a_budget_within_the_warm_up_is_warned_about(tmp_path):
    """rl_zoo3 would train no update and save an untrained "best" model without a word."""
    conf = tmp_path / "tiny.yml"
    conf.write_text(TINY_YAML)
    out = zoo("train", "--algo", "hsac", "--env", POINT, "-conf", str(conf), "-n", "50", "-f", str(tmp_path / "logs"))
    assert "-n 50 is at or below learning_starts 50: the run ends in its warm-up" in out.stderr, out.stderr[-3000:]


def test_a_study_whose_trials_stay_in_the_warm_up_is_warned_about(tmp_path):
    """In -optimize mode the zoo builds no model up front: the warning comes from the config's learning_starts."""
    conf = tmp_path / "tiny.yml"
    conf.write_text(TINY_YAML)
    out = zoo(
        "train", "--algo", "hsac", "--env", POINT, "-conf", str(conf), "-n", "50", "-optimize", "--n-trials", "1",
        "--n-evaluations", "1", "--eval-episodes", "1", "--no-optim-plots", "-f", str(tmp_path / "logs"),
    )  # fmt: skip
    assert "-n 50 is at or below learning_starts 50: every trial ends in its warm-up" in out.stderr, out.stderr[-3000:]


def test_continuing_a_model_keeps_its_subgoals(trained, tmp_path):
    """-i loads with the config's hyperparameters as keywords: a changed subgoal period is refused by name."""
    model = next((trained / "logs" / "hsac").glob("*/" + POINT + ".zip"))
    proc = subprocess.run(
        [sys.executable, "-m", "sb3_shiro.zoo", "train", "--algo", "hsac", "--env", POINT, "-conf", str(trained / "tiny.yml"),
         "--variant", "shiro-bl", "-i", str(model), "-n", "100", "-params", "subgoal_freq:5", "-f", str(tmp_path / "logs")],
        cwd=ROOT, env=dict(os.environ, OMP_NUM_THREADS="1"), capture_output=True, text=True, timeout=180,
    )  # fmt: skip
    assert proc.returncode != 0
    assert "load cannot change subgoal_freq (saved: 10, given: 5)" in proc.stderr, proc.stderr[-3000:]


def test_continuing_a_model_with_its_own_hyperparameters_trains_on(trained, tmp_path):
    """-i passes the config's hyperparameters (the variant's levels included) to load again: taken, not refused."""
    model = next((trained / "logs" / "hsac").glob("*/" + POINT + ".zip"))
    proc = subprocess.run(
        [sys.executable, "-m", "sb3_shiro.zoo", "train", "--algo", "hsac", "--env", POINT, "-conf", str(trained / "tiny.yml"),
         "--variant", "shiro-bl", "-i", str(model), "-n", "100", "-f", str(tmp_path / "logs")],
        cwd=ROOT, env=dict(os.environ, OMP_NUM_THREADS="1"), capture_output=True, text=True, timeout=180,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    saved = next((tmp_path / "logs" / "hsac").glob("*/" + POINT + ".zip"))
    from sb3_shiro.hsac import HierarchicalSAC

    continued = HierarchicalSAC.load(saved)  # the zoo counts -n from 0 again (reset_num_timesteps), as for SB3's own
    assert continued.num_timesteps == 100 and continued.level_options["low"]["kind"] == "sac"


def test_warn_if_no_update_only_within_the_warm_up():
    from sb3_shiro.hsac import HierarchicalSAC
    from sb3_shiro.zoo import warn_if_no_update

    model = HierarchicalSAC("GoalMlp", POINT, learning_starts=50, buffer_size=10, policy_kwargs=dict(net_arch=[8]))
    with pytest.warns(UserWarning, match="no gradient update"):
        assert warn_if_no_update(model, 50)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert not warn_if_no_update(model, 51) and not warn_if_no_update(object(), 1)


# ------------------------------------------------------------------------------------------------
# shipped configs
BUILD_SCRIPT = textwrap.dedent(
    """
    import sys, yaml
    from gymnasium import spaces
    from sb3_contrib import TQC, CrossQ
    from stable_baselines3 import SAC
    from sb3_shiro import VARIANTS, HierarchicalSAC
    from sb3_shiro.zoo import default_config, make_model, register

    log_folder = sys.argv[1]
    flat = {"sac": SAC, "tqc": TQC, "crossq": CrossQ}
    other_kinds = [
        dict(low_learner="crossq", buffer_size=1000),
        dict(high_learner="tqc", low_learner="sac", buffer_size=1000),
        dict(variant="shiro-bl-learned", reference="shiro-code", buffer_size=1000),
    ]
    for algo in ("hsac", "sac", "tqc", "crossq"):
        path = default_config(algo, "ShiroAntMaze-v0")
        assert path.endswith(f"zoo_configs/{algo}.yml"), path
        with open(path) as f:
            env_ids = list(yaml.safe_load(f))
        ours = ["ShiroAntMaze-v0", "ShiroAntPush-v0", "ShiroAntFall-v0", "ShiroPointMaze-v0"]
        robotics = ["AntMaze_UMaze-v5", "PointMaze_Medium-v3"] if algo == "hsac" else []
        assert env_ids == ours + robotics, env_ids
        for env_id in env_ids:
            # the entry exactly as shipped (-conf omitted: the bridge's default), then every other variant
            # (as --variant / --hyperparams variant:... would set it; small buffers to keep this quick)
            runs = [None] + ([dict(variant=v, buffer_size=1000) for v in sorted(VARIANTS)] + other_kinds if algo == "hsac" else [])
            for override in runs:
                model, saved = make_model(env_id, algo, hyperparams=override, log_folder=log_folder)
                success = "success" if env_id in robotics else "is_success"
                assert saved["monitor_kwargs"] == f"dict(info_keywords=('{success}',))"
                if algo == "hsac":
                    assert isinstance(model, HierarchicalSAC)
                    assert model.variant == (override or {}).get("variant", "shiro-hl-learned")
                    assert model.reference == (override or {}).get("reference", "paper")
                    if model.reference == "shiro-code":
                        assert model.policy.low.policy_delay == 2 and model._correction_fitness == "mean"
                    assert [c for c in saved["callback"] if "KLDivergence" in str(c)], saved["callback"]
                    assert (model.gamma, model.tau, model.batch_size, model.subgoal_freq) == (0.99, 0.005, 100, 10)
                    assert (model.high_reward_scale, model.low_reward_scale) == (0.1, 1.0)
                    assert model.lr_schedule(1.0) == 1e-3 and model.actor_learning_rate == 1e-4
                    kinds = {level: opts["kind"] for level, opts in model.level_options.items()}
                    expected = {l: (override or {}).get(f"{l}_learner", VARIANTS[model.variant][f"{l}_learner"]) for l in ("high", "low")}
                    assert kinds == expected, (kinds, expected)
                    assert model.subgoal_key == ("achieved_goal" if env_id in robotics else "observation")
                else:
                    assert type(model) is flat[algo] and model.batch_size == 100
                    # CrossQ has no Dict policy: the shipped config flattens the observation (30 + 2 + 2 dims on the Ant)
                    flattened = isinstance(model.observation_space, spaces.Box)
                    assert flattened == (algo == "crossq"), model.observation_space
                net = model.policy.net_arch
                net = net if isinstance(net, list) else net["pi"]
                assert net == ([64, 64] if "PointMaze" in env_id else [300, 300]), net
                if override is None:
                    assert model.buffer_size == 200_000 and model.learning_starts == 2500
                model.env.close()
                print("built", algo, env_id, override, flush=True)

    # the KL constraint's YAML keys are constructor keywords
    model, saved = make_model("ShiroPointMaze-v0", "hsac", log_folder=log_folder, hyperparams=dict(
        variant="shiro-bl-learned", buffer_size=1000, low_kl_target=1e-4, low_kl_multiplier_lr=0.02))
    constraint = model.policy.low.kl_constraint
    assert (constraint.target, constraint.multiplier_lr, saved["low_kl_target"]) == (1e-4, 0.02, 1e-4), saved
    model.env.close()

    from rl_zoo3.utils import ALGOS
    register()  # idempotent
    ALGOS["hsac"] = SAC
    try:
        register()
    except RuntimeError as e:
        assert "refusing" in str(e)
    else:
        raise AssertionError("register() replaced a foreign 'hsac' entry")
    print("ALL OK")
    """
)


@pytest.mark.slow  # over 8 s on a loaded 2-core machine
def test_every_shipped_entry_and_variant_builds_a_model(tmp_path):
    out = run(["-c", BUILD_SCRIPT, str(tmp_path / "logs")]).stdout
    # per env: the shipped entry, the seven presets, two other-kind pairs and SHIRO's code's mode
    assert "ALL OK" in out and out.count("built hsac") == 6 * 11
    assert out.count("built sac") == out.count("built tqc") == out.count("built crossq") == 4


# ------------------------------------------------------------------------------------------------
# Optuna
@pytest.mark.slow  # over 8 s on a loaded 2-core machine
def test_optimize_two_trials_with_sqlite_storage_then_reload_a_trial(tmp_path):
    conf = tmp_path / "tiny.yml"
    conf.write_text(TINY_YAML)
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    zoo(
        "train",
        "--algo",
        "hsac",
        "--env",
        POINT,
        "-conf",
        str(conf),
        "-f",
        str(tmp_path / "logs"),
        "-optimize",
        "--n-trials",
        "2",
        "--n-jobs",
        "1",
        "--no-optim-plots",
        "--storage",
        storage,
        "--study-name",
        "hsac-test",
        "-n",
        "300",
        "--n-evaluations",
        "1",
        "--eval-episodes",
        "1",
        "--sampler",
        "random",
        "--pruner",
        "none",
        "--optimization-log-path",
        str(tmp_path / "trials"),
        "--seed",
        "1",
    )
    study = optuna.load_study(study_name="hsac-test", storage=storage)
    trials = study.get_trials(states=[optuna.trial.TrialState.COMPLETE])
    assert len(trials) == 2
    assert {
        "subgoal_freq",
        "learning_rate",
        "actor_learning_rate",
        "high_reward_scale",
        "low_reward_scale",
        "high_net",
        "low_net",
        "high_ent_coef_init",
        "low_noise_std",
        "ent_coef_learning_rate",
    } == set(trials[0].params)
    assert list((tmp_path / "logs" / "hsac").glob("report_*.csv"))  # pandas wrote the report

    from sb3_shiro import HierarchicalSAC
    from sb3_shiro.zoo import NET_ARCHS

    # the sampled sizes were merged into the YAML's policy_kwargs (activation_fn and net_arch survived)
    model = HierarchicalSAC.load(tmp_path / "trials" / "trial_0" / "best_model.zip", buffer_size=1, high_buffer_size=1)
    import torch.nn as nn

    assert model.policy.activation_fn is nn.Tanh and model.policy.net_arch == [16, 16]
    assert model.policy.high_net_arch == NET_ARCHS[trials[0].params["high_net"]]
    assert model.subgoal_freq == trials[0].params["subgoal_freq"]
    assert model.level_options["high"]["ent_coef"] == f"auto_{trials[0].params['high_ent_coef_init']}"

    # reload trial 1 from the storage (the zoo ignores --trial-id 0): converted and merged the same way
    zoo(
        "train",
        "--algo",
        "hsac",
        "--env",
        POINT,
        "-conf",
        str(conf),
        "-f",
        str(tmp_path / "reload"),
        "--storage",
        storage,
        "--study-name",
        "hsac-test",
        "--trial-id",
        "1",
        "-n",
        "60",
        "--eval-freq",
        "-1",
    )
    config = load_yaml(tmp_path / "reload" / "hsac" / f"{POINT}_1" / POINT / "config.yml")
    p = trials[1].params
    assert config["subgoal_freq"] == p["subgoal_freq"] and config["high_ent_coef"] == f"auto_{p['high_ent_coef_init']}"
    merged = eval(config["policy_kwargs"], {"nn": nn})
    assert merged == dict(
        net_arch=[16, 16], activation_fn=nn.Tanh, high_net_arch=NET_ARCHS[p["high_net"]], low_net_arch=NET_ARCHS[p["low_net"]]
    )


# ------------------------------------------------------------------------------------------------
# the bridge's pure helpers (no rl_zoo3 import)
def test_importing_the_bridge_does_not_import_rl_zoo3():
    import gymnasium

    time_limit = gymnasium.wrappers.TimeLimit
    import sb3_shiro.zoo  # noqa: F401

    assert "rl_zoo3" not in sys.modules and gymnasium.wrappers.TimeLimit is time_limit


def test_prepare_train_args_variant_and_default_config():
    from sb3_shiro.zoo import prepare_train_args

    shipped = str(ROOT / "zoo_configs" / "hsac.yml")
    args = prepare_train_args(["--algo", "hsac", "--env", POINT, "--variant", "hiro"])
    assert args == ["-conf", shipped, "--algo", "hsac", "--env", POINT, "--hyperparams", "variant:'hiro'"]
    # merged into the user's (last) --hyperparams, whose other entries stay; an explicit -conf is kept
    args = prepare_train_args(
        [
            "--algo",
            "hsac",
            "--variant=shiro-bl",
            "-conf",
            "x.yml",
            "--hyperparams=learning_starts:10",
            "batch_size:64",
            "--seed",
            "1",
        ]
    )
    assert args == [
        "--algo",
        "hsac",
        "-conf",
        "x.yml",
        "--hyperparams",
        "variant:'shiro-bl'",
        "learning_starts:10",
        "batch_size:64",
        "--seed",
        "1",
    ]
    for algo in ("sac", "tqc", "crossq"):
        conf = str(ROOT / "zoo_configs" / f"{algo}.yml")
        assert prepare_train_args(["--algo", algo, "--env", POINT])[:2] == ["-conf", conf]
    assert prepare_train_args(["--algo", "sac", "--env", "Pendulum-v1"]) == ["--algo", "sac", "--env", "Pendulum-v1"]
    # a name with the command line's modifiers is passed whole: HierarchicalSAC reads it as the command line does
    args = prepare_train_args(
        ["--algo", "hsac", "--env", POINT, "--variant", "shiro-bl+low=tqc+code", "-params", "n_timesteps:10"]
    )
    assert args[-3:] == ["-params", "variant:'shiro-bl+low=tqc+code'", "n_timesteps:10"]
    for bad, match in (
        (["--algo", "hsac", "--variant", "nope"], "unknown variant 'nope'"),
        (["--algo", "sac", "--variant", "hiro"], "applies to --algo hsac"),
        (["--algo", "hsac", "--variant", "hiro", "-params", "variant:'shiro-hl'"], "variant is given both"),
        (["--algo", "hsac", "--variant", "hiro+code"], "neither level is SAC"),
        (["--algo", "hsac", "--variant", "sac"], "flat baseline: use --algo sac"),
        (["--algo", "hsac", "--variant", "shiro-hl+code", "--hyperparams", "reference:'paper'"], "reference is given both"),
        (["--algo", "hsac", "--variant", "hiro+low=tqc", "--hyperparams", "low_learner:'td3'"], "low_learner is given both"),
        (["--algo", "hsac", "-params", "learning_starts:10", "-params", "batch_size:64"], "-params and -params: "),
        (["--algo", "sac", "--hyperparams", "a:1", "-params", "b:2"], "hyperparameters given 2 times; rl_zoo3 keeps only"),
    ):
        with pytest.raises(SystemExit, match=match):
            prepare_train_args(bad)


@pytest.mark.parametrize("variant", ["hiro", "shiro-hl", "shiro-ll-learned", "shiro-bl-learned"])
def test_sampler_merges_policy_kwargs_and_converter_reproduces_it(variant):
    import gymnasium as gym
    import torch.nn as nn

    import sb3_shiro.zoo as bridge
    from sb3_shiro import VARIANTS, HierarchicalSAC

    base = dict(variant=variant, policy_kwargs=dict(net_arch=[16, 16], activation_fn=nn.Tanh, n_critics=2))
    bridge._SAMPLER_CONTEXT.hyperparams = base  # what the bridge's ExperimentManager.objective sets
    try:
        trial = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0)).ask()
        sampled = bridge.sample_hsac_params(trial, 2, 1, {})
    finally:
        del bridge._SAMPLER_CONTEXT.hyperparams
    preset = VARIANTS[variant]
    for level in ("high", "low"):
        ent = preset.get(f"{level}_ent_coef")
        if preset[f"{level}_learner"] == "td3":
            assert f"{level}_noise_std" in sampled and f"{level}_ent_coef" not in sampled
        elif isinstance(ent, str):  # learned: the initial value is sampled
            assert sampled[f"{level}_ent_coef"].startswith("auto_")
        else:
            assert isinstance(sampled[f"{level}_ent_coef"], float)
    assert ("ent_coef_learning_rate" in sampled) == any(str(v).startswith("auto") for v in preset.values())
    pk = sampled["policy_kwargs"]
    assert pk["activation_fn"] is nn.Tanh and pk["n_critics"] == 2 and pk["net_arch"] == [16, 16]
    assert pk["high_net_arch"] in bridge.NET_ARCHS.values() and pk["low_net_arch"] in bridge.NET_ARCHS.values()
    # the converter (used when a trial is reloaded) gives the same keywords from trial.params
    converted = bridge.convert_hsac_params(trial.params)
    assert converted["policy_kwargs"] == {k: pk[k] for k in ("high_net_arch", "low_net_arch")}

    def flat(d):
        return {k: v for k, v in d.items() if k != "policy_kwargs"}

    assert flat(converted) == flat(sampled)
    model = HierarchicalSAC("GoalMlp", gym.make(POINT), variant=variant, buffer_size=500, device="cpu", **sampled)
    assert model.policy.high_net_arch == pk["high_net_arch"] and model.subgoal_freq == sampled["subgoal_freq"]


@pytest.mark.parametrize(
    "kinds",
    [
        dict(low_learner="crossq"),
        dict(variant="hiro", high_learner="tqc", low_learner="crossq"),
        dict(variant="shiro-bl", low_learner="tqc"),
    ],
)
def test_sampler_treats_crossq_and_tqc_levels_as_sac_levels(kinds):
    """A CrossQ or TQC level has SAC's temperature: the sampler samples it (constant or initial value), not a
    TD3 noise, and the sampled keywords build the model."""
    import gymnasium as gym

    import sb3_shiro.zoo as bridge
    from sb3_shiro import VARIANTS, HierarchicalSAC

    bridge._SAMPLER_CONTEXT.hyperparams = dict(kinds, policy_kwargs=dict(net_arch=[16, 16]))
    try:
        trial = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=1)).ask()
        sampled = bridge.sample_hsac_params(trial, 2, 1, {})
    finally:
        del bridge._SAMPLER_CONTEXT.hyperparams
    preset = VARIANTS[kinds.get("variant", "shiro-hl-learned")]
    for level in ("high", "low"):
        kind = kinds.get(f"{level}_learner", preset[f"{level}_learner"])
        if kind == "td3":
            assert f"{level}_noise_std" in sampled and f"{level}_ent_coef" not in sampled
        else:
            assert f"{level}_noise_std" not in sampled
            ent = preset.get(f"{level}_ent_coef", "auto")  # a preset's TD3 level replaced: "auto" (learned)
            assert isinstance(sampled[f"{level}_ent_coef"], str if isinstance(ent, str) else float)
    model = HierarchicalSAC("GoalMlp", gym.make(POINT), buffer_size=500, device="cpu", **kinds, **sampled)
    assert model.policy.low.kind == kinds["low_learner"]


def test_flat_crossq_trains_and_evaluates_on_flattened_observations(tmp_path):
    """The shipped crossq.yml through the zoo: FlattenObservation on the training and the evaluation env."""
    zoo(
        "train",
        "--algo",
        "crossq",
        "--env",
        POINT,
        "-f",
        str(tmp_path / "logs"),
        "-n",
        "300",
        "--eval-freq",
        "150",
        "--eval-episodes",
        "1",
        "--seed",
        "0",
        "--hyperparams",
        "learning_starts:100",
        "buffer_size:1000",
    )
    run_dir = tmp_path / "logs" / "crossq" / f"{POINT}_1"
    assert (run_dir / f"{POINT}.zip").is_file()
    assert np.load(run_dir / "evaluations.npz")["timesteps"].tolist() == [150, 300]
