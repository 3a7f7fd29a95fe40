"""Fingerprints of fixed-seed training runs: a refactor that leaves the numerics unchanged leaves them equal.

    python scripts/param_fingerprint.py --out before.json        # on the old commit
    python scripts/param_fingerprint.py --compare before.json    # on the new one: exits 1 on any difference
                                                                 # (variants the file lacks are listed, not compared)

Each variant (the seven presets, a CrossQ and a TQC low level, and SHIRO's code's mode of the presets with a SAC
level, ``PRESET+code``) trains on ``--env`` (ShiroPointMaze-v0; ShiroAntMaze-v0 checks the Ant too) for
``--steps`` env steps from seed 3 with small nets; the fingerprint is a SHA-256 of every parameter, buffer
and optimiser state of both levels, in a fixed order, and of what ``predict`` then does: the actions and
subgoal states of 25 deterministic and 25 stochastic steps on two seeded envs (episode starts included).

``--code DIR`` fingerprints the ``sb3_shiro`` package of another checkout (a git worktree of an older commit)
with this venv's packages, so that two commits are compared under the same libraries (a pinned long run's code
against the commit it must train as):

    python scripts/param_fingerprint.py --code ../old_worktree --variants hiro --out old.json
    python scripts/param_fingerprint.py --variants hiro --compare old.json
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys

import numpy as np
import torch as th
from stable_baselines3.common.env_util import make_vec_env

import sb3_shiro  # noqa: F401  (registers the envs)
from sb3_shiro import HierarchicalSAC
from sb3_shiro.cli_options import hierarchy_variant
from sb3_shiro.common.arguments import at_least, existing_dir, existing_file, file_to_write
from sb3_shiro.hsac.config import parse_variant
from sb3_shiro.hsac.levels import VARIANTS

#: whether ``HierarchicalSAC`` is another checkout's (``--code``)
OTHER_CODE = False
VARIANT_NAMES = (
    *sorted(VARIANTS),
    "shiro-hl-learned+low=crossq",
    "shiro-hl-learned+low=tqc",
    *(f"{v}+code" for v in sorted(VARIANTS) if v != "hiro"),
)


def fingerprint(model: HierarchicalSAC) -> str:
    """SHA-256 of both levels' state dicts and optimiser states (tensors as raw bytes, in key order)."""
    h = hashlib.sha256()
    for level in ("high", "low"):
        learner = getattr(model.policy, level)
        for name, value in learner.state_dict().items():
            if isinstance(value, th.Tensor):
                h.update(name.encode())
                h.update(value.detach().cpu().contiguous().numpy().tobytes())
        for opt_name, opt in sorted(learner.optimizers().items()):
            for i, state in sorted(opt.state_dict()["state"].items()):
                for key, value in sorted(state.items()):
                    h.update(f"{level}.{opt_name}.{i}.{key}".encode())
                    h.update(np.asarray(value.cpu() if isinstance(value, th.Tensor) else value).tobytes())
    return h.hexdigest()


def predict_fingerprint(model: HierarchicalSAC, env_id: str = "ShiroPointMaze-v0", steps: int = 25) -> str:
    """SHA-256 of ``predict``'s actions and subgoal states over ``steps`` deterministic, then ``steps``
    stochastic steps on two seeded envs (each reset counted as an episode start)."""
    h = hashlib.sha256()
    env = make_vec_env(env_id, n_envs=2, seed=11)
    obs, state, starts = env.reset(), None, np.ones(2, dtype=bool)
    th.manual_seed(5)
    for i in range(2 * steps):
        actions, state = model.predict(obs, state, episode_start=starts, deterministic=i < steps)
        for value in (actions, *state):
            h.update(np.ascontiguousarray(value).tobytes())
        obs, _, starts, _ = env.step(actions)
    return h.hexdigest()


def run(variant: str, steps: int, env_id: str = "ShiroPointMaze-v0") -> str:
    th.set_num_threads(1)
    # another checkout's code (--code) may predate names with modifiers: it gets the preset and their keywords
    preset, learners = parse_variant(variant)
    hierarchy = dict(variant=preset, **learners) if OTHER_CODE else dict(variant=variant)
    model = HierarchicalSAC("GoalMlp", env_id, seed=3, learning_starts=300, policy_kwargs=dict(net_arch=[32, 32]), **hierarchy)
    model.learn(steps)
    return f"{fingerprint(model)}:{predict_fingerprint(model, env_id)}"


def use_code(folder: str) -> None:
    """Import ``sb3_shiro`` (and register its envs) from the checkout in ``folder`` instead of the installed one:
    this module's ``HierarchicalSAC`` becomes that code's."""
    global HierarchicalSAC, OTHER_CODE
    OTHER_CODE = True
    for name in [m for m in sys.modules if m == "sb3_shiro" or m.startswith("sb3_shiro.")]:
        del sys.modules[name]
    sys.path.insert(0, os.path.abspath(folder))
    import sb3_shiro as other  # (imported here: after the path is set)

    if os.path.dirname(os.path.abspath(other.__file__)) != os.path.join(os.path.abspath(folder), "sb3_shiro"):
        raise RuntimeError(f"sb3_shiro was imported from {other.__file__}, not from {folder}")
    HierarchicalSAC = other.HierarchicalSAC


def read_fingerprints(path: str) -> dict:
    """The ``{"steps": N, "fingerprints": {variant: hash}}`` of an ``--out`` file; ``ValueError`` says what is wrong."""
    try:
        with open(path) as f:
            before = json.load(f)
    except json.JSONDecodeError as err:
        raise ValueError(f"{path!r} is not JSON ({err})") from None
    if not (
        isinstance(before, dict) and isinstance(before.get("steps"), int) and isinstance(before.get("fingerprints"), dict)
    ):
        raise ValueError(f"{path!r} is no fingerprint file (a --out file: steps and fingerprints)")
    return before


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=at_least(1), default=1500, help="env steps each variant trains")
    parser.add_argument("--variants", type=hierarchy_variant, nargs="+", default=list(VARIANT_NAMES))
    parser.add_argument("--env", default="ShiroPointMaze-v0", choices=("ShiroPointMaze-v0", "ShiroAntMaze-v0"))
    parser.add_argument("--code", type=existing_dir, help="fingerprint the sb3_shiro package of this checkout instead")
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--out", type=file_to_write, help="write the fingerprints to this JSON file")
    group.add_argument("--compare", type=existing_file, help="compare with the fingerprints in this JSON file")
    args = parser.parse_args(argv)
    before = None
    if args.out and not os.path.isdir(os.path.dirname(os.path.abspath(args.out))):
        parser.error(f"argument --out: {os.path.dirname(args.out)!r} is not a folder")
    if args.compare:  # everything that would stop the comparison is checked before the training
        try:
            before = read_fingerprints(args.compare)
        except ValueError as err:
            parser.error(f"argument --compare: {err}")
        if before["steps"] != args.steps:
            parser.error(f"argument --compare: {args.compare} was made with --steps {before['steps']}, not {args.steps}")
        if before.get("env", "ShiroPointMaze-v0") != args.env:
            parser.error(f"argument --compare: {args.compare} was made with --env {before.get('env')}, not {args.env}")
        if not any(v in before["fingerprints"] for v in args.variants):
            print(
                f"nothing to compare: {args.compare} has none of the variants {', '.join(args.variants)} "
                f"(it has {', '.join(before['fingerprints']) or 'none'})",
                file=sys.stderr,
            )
            sys.exit(1)
    if args.code:
        if not os.path.isfile(os.path.join(args.code, "sb3_shiro", "__init__.py")):
            parser.error(f"argument --code: {args.code!r} holds no sb3_shiro package")
        use_code(args.code)
    prints = {}
    for v in args.variants:
        prints[v] = run(v, args.steps, args.env)
        print(f"{v:<32} {prints[v][:16]}", flush=True)
    if before is None:
        with open(args.out, "w") as f:
            json.dump({"steps": args.steps, "env": args.env, "fingerprints": prints}, f, indent=1)
        return
    new = [v for v in prints if v not in before["fingerprints"]]
    differ = [v for v in prints if v not in new and before["fingerprints"][v] != prints[v]]
    if new:  # variants the file predates: nothing to compare them with
        print(f"not in {args.compare}: {', '.join(new)}")
    print(f"identical ({len(prints) - len(new)} variants)" if not differ else f"DIFFERENT: {', '.join(differ)}")
    sys.exit(1 if differ else 0)


if __name__ == "__main__":
    main()
