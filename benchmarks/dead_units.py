"""Why the low-level critic's ReLU units die: dead units and subnormal Adam states under each suspect.

    python -m benchmarks.dead_units                          # 5k low-level updates per setting
    python -m benchmarks.dead_units --updates 2000 --settings baseline mse
    python -m benchmarks.dead_units --checkpoint RUN/checkpoints/step_N   # count them in a real run too

A unit is dead when its ReLU output is 0 on every input of a fixed probe (2,000 transitions of the
buffer). Each setting starts from the same paper-size ShiroAntMaze-v0 model and the same buffer of
warm-up transitions (random actions and subgoals), then runs ``--updates`` updates of the low level
alone (critic lr 1e-3, batch 100, TD3 as in HIRO), changing one suspect at a time:

- ``baseline``: the paper's settings (Huber loss, critic lr 1e-3, raw inputs, reward -||s + g - s'||);
- ``lr3e-4``: critic learning rate 3e-4;
- ``mse``: squared-error critic loss instead of Huber;
- ``reward0.1``: intrinsic rewards x0.1 (smaller target values);
- ``standardized``: every input column of the low level standardized with the buffer's mean and std;
- ``no_time``: the time feature (observation entry 29) zeroed.

This is a diagnostic: it changes nothing in the library's defaults.
"""

from __future__ import annotations

import argparse

import torch as th

import sb3_shiro  # noqa: F401  (registers the envs)
from benchmarks.subnormals import checkpoint_problem, subnormal_count
from sb3_shiro import HierarchicalSAC
from sb3_shiro.common.arguments import at_least, existing_dir
from sb3_shiro.hsac.buffers import LowLevelBuffer
from sb3_shiro.learners.base import LevelLearner

SETTINGS = ("baseline", "lr3e-4", "mse", "reward0.1", "standardized", "no_time")
TIME_FEATURE = 29  # the Ant observation's 0.001 * t entry


@th.no_grad()
def dead_units(learner: LevelLearner, obs: th.Tensor, actions: th.Tensor) -> list[int]:
    """Dead hidden units per critic layer (summed over the ensemble members) on the probe inputs."""
    x = th.cat([obs, actions], dim=-1)
    counts = []
    for layer in learner.critic.layers[:-1]:
        x = learner.critic.activation(layer(x))  # (members, batch, units)
        counts.append(int((x <= 0).all(dim=1).sum()))
    return counts


def critic_adam_subnormals(learner: LevelLearner) -> int:
    return sum(
        subnormal_count(v)
        for state in learner.critic_optimizer.state.values()
        for v in state.values()
        if isinstance(v, th.Tensor) and v.dim() > 0
    )


def apply_setting(buf: LowLevelBuffer, setting: str) -> None:
    """Change the buffer's inputs or rewards in place for the data-side suspects."""
    n = buf.size()
    if setting == "reward0.1":
        buf.rewards[:n] *= 0.1
    elif setting == "no_time":
        buf.obs[:n, TIME_FEATURE] = 0.0
        buf.next_obs[:n, TIME_FEATURE] = 0.0
    elif setting == "standardized":
        mean, std = buf.obs[:n].mean(0), buf.obs[:n].std(0).clamp_min(1e-6)
        buf.obs[:n] = (buf.obs[:n] - mean) / std
        buf.next_obs[:n] = (buf.next_obs[:n] - mean) / std


def run_setting(setting: str, warmup: int, updates: int, report: list[int], seed: int) -> list[tuple[int, list[int], int]]:
    kwargs = dict(critic_loss="mse") if setting == "mse" else {}
    if setting == "lr3e-4":
        kwargs["learning_rate"] = 3e-4
    model = HierarchicalSAC(
        "GoalMlp",
        "ShiroAntMaze-v0",
        variant="hiro",
        learning_starts=warmup,
        seed=seed,
        buffer_size=warmup,
        flush_denormal=False,
        **kwargs,
    )
    model.learn(warmup, progress_bar=False)  # warm-up only: no update yet
    buf, low = model.replay_buffer, model.policy.low
    apply_setting(buf, setting)
    probe = buf.sample(2000)
    th.manual_seed(seed)
    rows, done = [], 0
    for target in [0, *report]:
        while done < target:
            low.update(buf.sample(100))
            done += 1
        rows.append((done, dead_units(low, probe.obs, probe.actions), critic_adam_subnormals(low)))
    return rows


def from_checkpoint(path: str) -> None:
    """Dead units and subnormals of the low critic of a real run's checkpoint (its own buffer as probe)."""
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_shiro.checkpoints import load_checkpoint

    model = load_checkpoint(path, make_vec_env("ShiroAntMaze-v0", n_envs=1))
    probe = model.replay_buffer.sample(2000)
    low = model.policy.low
    units = [layer.out_features * layer.n for layer in low.critic.layers[:-1]]
    print(
        f"{path} ({model.num_timesteps} steps, {model.variant}): low critic dead units per layer "
        f"{dead_units(low, probe.obs, probe.actions)} of {units}; Adam subnormals {critic_adam_subnormals(low)}"
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--settings", nargs="+", default=list(SETTINGS), choices=SETTINGS)
    parser.add_argument(
        "--warmup", type=at_least(1), default=5000, help="warm-up transitions: the buffer (and its capacity) of every setting"
    )
    parser.add_argument("--updates", type=at_least(0), default=5000, help="low-level updates per setting")
    parser.add_argument("--seed", type=at_least(0), default=0)
    parser.add_argument(
        "--checkpoint", type=existing_dir, nargs="*", default=[], help="also count in these checkpoint folders"
    )
    args = parser.parse_args(argv)
    for path in args.checkpoint:
        if problem := checkpoint_problem(path):
            parser.error(f"argument --checkpoint: {problem}")
    th.set_num_threads(1)
    for path in args.checkpoint:
        from_checkpoint(path)
    report = sorted({min(args.updates, n) for n in (500, 1000, 2500, args.updates)})
    print(
        f"low critic (2 members x 300 units per layer): dead units [layer 1, layer 2] and Adam subnormals, "
        f"after N low-level updates on {args.warmup} warm-up transitions"
    )
    for setting in args.settings:
        rows = run_setting(setting, args.warmup, args.updates, report, args.seed)
        cells = "  ".join(f"{n:>5}: {d} {s:>6}" for n, d, s in rows)
        print(f"  {setting:<13} {cells}", flush=True)


if __name__ == "__main__":
    main()
