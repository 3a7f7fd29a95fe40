"""HIRO's off-policy correction: relabel each sampled high-level subgoal with the candidate that makes
the *current* low-level policy most likely to have produced the stored low-level actions.

Candidates (Nachum et al. 2018, sec. 3.3 and app. C.3; the official ``sample_best_meta_actions``):
the stored subgoal, ``s_{t+c} - s_t`` and ``n_candidates - 2`` Gaussian draws around it with std
``0.5 x half-range``, all clipped to the subgoal box. Each candidate ``g`` is carried through the
segment with the multi-step transition ``g_{t+i} = g + s_t - s_{t+i}`` and scored over the segment's
real steps (padding past ``seg_len`` is masked) in one batched pass over batch x candidates x c.

Fitness:
* ``"mean"``: ``-sum_i ||a_i - mu(s_i, g_i)||^2`` in the scaled action box, i.e. the squared error
  divided by the squared half-range, as in HIRO's code (and SHIRO's, also for SAC levels).
* ``"log_prob"``: the SAC low level's log-likelihood of the stored actions (pre-tanh Gaussian; the
  tanh Jacobian does not depend on the candidate, so it is dropped). This is the maximum-likelihood
  reading of the paper's criterion for a stochastic policy and our default for a SAC low level.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch as th

from sb3_shiro.common.learners import LevelLearner, SACLearner

FITNESSES = ("mean", "log_prob")
PRECISIONS = ("float32", "bfloat16")


class CorrectionResult(NamedTuple):
    """The relabelled subgoals (absolute units) and which candidate won (0 = the stored one)."""

    subgoals: th.Tensor
    best_index: th.Tensor


def resolve_fitness(fitness: str, low: LevelLearner) -> str:
    """``"auto"`` means the log-likelihood for a SAC low level and the mean-action error for TD3."""
    if fitness == "auto":
        return "log_prob" if isinstance(low, SACLearner) else "mean"
    if fitness not in FITNESSES:
        raise ValueError(f"correction_fitness {fitness!r} unknown; choose 'auto' or one of {FITNESSES}")
    if fitness == "log_prob" and not isinstance(low, SACLearner):
        raise ValueError("correction_fitness 'log_prob' needs a SAC low level; a TD3 low level has no likelihood")
    return fitness


def candidate_subgoals(
    subgoals: th.Tensor,
    start: th.Tensor,
    end: th.Tensor,
    low: th.Tensor,
    high: th.Tensor,
    n_candidates: int,
    std_scale: float = 0.5,
) -> th.Tensor:
    """``(batch, n_candidates, k)``: stored subgoal, ``end - start``, and Gaussian draws, all clipped."""
    if n_candidates < 2:
        raise ValueError(f"n_candidates must be >= 2 (the stored subgoal and s_(t+c) - s_t), got {n_candidates}")
    loc = end - start
    std = std_scale * (high - low) / 2
    draws = loc.unsqueeze(1) + th.randn(loc.shape[0], n_candidates - 2, loc.shape[1], device=loc.device) * std
    cands = th.cat([subgoals.unsqueeze(1), loc.unsqueeze(1), draws], dim=1)
    return th.maximum(th.minimum(cands, high), low)


def segment_goals(candidates: th.Tensor, seg_sub: th.Tensor) -> th.Tensor:
    """Multi-step goal transition: ``(B, K, k)`` candidates and ``(B, c, k)`` subgoal-dimension
    observations -> ``(B, K, c, k)`` goals ``g + s_0 - s_i``."""
    drift = seg_sub[:, :1, :] - seg_sub  # (B, c, k): s_0 - s_i
    return candidates.unsqueeze(2) + drift.unsqueeze(1)


def score_candidates(
    low: LevelLearner,
    candidates: th.Tensor,
    seg_obs: th.Tensor,
    seg_actions: th.Tensor,
    seg_len: th.Tensor,
    subgoal_indices: th.Tensor,
    fitness: str,
) -> th.Tensor:
    """Fitness ``(B, K)`` of every candidate, summed over each segment's real steps."""
    batch, n_cand, _ = candidates.shape
    c = seg_obs.shape[1]
    goals = segment_goals(candidates, seg_obs.index_select(-1, subgoal_indices))  # (B, K, c, k)
    obs = seg_obs.unsqueeze(1).expand(batch, n_cand, c, seg_obs.shape[-1])
    inputs = th.cat([obs, goals], dim=-1).reshape(batch * n_cand * c, -1)
    actions = seg_actions.unsqueeze(1).expand(batch, n_cand, c, seg_actions.shape[-1])
    if fitness == "mean":
        mu = low.actor(inputs).float().reshape(batch, n_cand, c, -1)
        per_step = -(actions - mu).pow(2).sum(-1)
    else:
        per_step = low.log_likelihood(inputs, actions.reshape(batch * n_cand * c, -1)).float().reshape(batch, n_cand, c)
    mask = (th.arange(c, device=seg_len.device).unsqueeze(0) < seg_len.unsqueeze(1)).to(per_step.dtype)
    return (per_step * mask.unsqueeze(1)).sum(-1)


def _row_fitness(
    low: LevelLearner,
    candidates: th.Tensor,
    seg_obs: th.Tensor,
    seg_sub: th.Tensor,
    seg_actions: th.Tensor,
    b: th.Tensor,
    k: th.Tensor,
    i: th.Tensor,
    fitness: str,
) -> th.Tensor:
    """Per-step fitness of candidate ``k`` of segment ``b`` at step ``i``, for flat index triples."""
    goal = candidates[b, k] + seg_sub[b, 0] - seg_sub[b, i]
    inputs = th.cat([seg_obs[b, i], goal], dim=-1)
    actions = seg_actions[b, i]
    if fitness == "mean":
        return -(actions - low.actor(inputs).float()).pow(2).sum(-1)
    return low.log_likelihood(inputs, actions).float()


def pruned_scores(
    low: LevelLearner,
    candidates: th.Tensor,
    seg_obs: th.Tensor,
    seg_actions: th.Tensor,
    seg_len: th.Tensor,
    subgoal_indices: th.Tensor,
    prune_steps: int,
) -> tuple[th.Tensor, int]:
    """Scores ``(B, K)`` whose argmax equals ``score_candidates``'s for the ``"mean"`` fitness, from
    fewer actor rows (branch and bound; returns the scores and the number of rows evaluated).

    Every per-step term of that fitness is <= 0, so a candidate's score over its first ``prune_steps``
    steps bounds its full score from above. The leader after those steps is scored in full; any
    candidate whose bound is already below the leader's full score cannot win and is dropped (its
    score is set to -inf); the rest are scored in full. Ties are kept, so the argmax (lowest index
    among equals) is the exact one up to float summation order.
    """
    batch, n_cand, _ = candidates.shape
    c = seg_obs.shape[1]
    dev = candidates.device
    seg_sub = seg_obs.index_select(-1, subgoal_indices)
    valid = th.arange(c, device=dev).unsqueeze(0) < seg_len.unsqueeze(1)  # (B, c)
    m = max(1, min(prune_steps, c))

    def rows(b: th.Tensor, k: th.Tensor, i: th.Tensor) -> th.Tensor:
        keep = valid[b, i]  # padded steps score 0 and are never evaluated
        out = th.zeros(b.shape[0], device=dev)
        if keep.any():
            out[keep] = _row_fitness(low, candidates, seg_obs, seg_sub, seg_actions, b[keep], k[keep], i[keep], "mean")
        return out, int(keep.sum())

    # 1. every candidate on the first m steps
    bb, kk, ii = th.meshgrid(th.arange(batch, device=dev), th.arange(n_cand, device=dev), th.arange(m, device=dev), indexing="ij")
    head, n_rows = rows(bb.reshape(-1), kk.reshape(-1), ii.reshape(-1))
    partial = head.reshape(batch, n_cand, m).sum(-1)
    if m == c:
        return partial, n_rows
    # 2. the leader on the remaining steps
    leader = partial.argmax(1)
    rest_steps = th.arange(m, c, device=dev)
    lb = th.arange(batch, device=dev).repeat_interleave(c - m)
    tail, n = rows(lb, leader.repeat_interleave(c - m), rest_steps.repeat(batch))
    n_rows += n
    best_full = partial[th.arange(batch, device=dev), leader] + tail.reshape(batch, c - m).sum(-1)
    # 3. the candidates that can still beat (or tie) the leader
    alive = partial >= best_full.unsqueeze(1)
    alive[th.arange(batch, device=dev), leader] = False
    scores = th.full_like(partial, -math.inf)
    scores[th.arange(batch, device=dev), leader] = best_full
    ab, ak = alive.nonzero(as_tuple=True)
    if ab.numel():
        tail, n = rows(ab.repeat_interleave(c - m), ak.repeat_interleave(c - m), rest_steps.repeat(ab.numel()))
        n_rows += n
        scores[ab, ak] = partial[ab, ak] + tail.reshape(-1, c - m).sum(-1)
    return scores, n_rows


@th.no_grad()
def relabel_subgoals(
    low: LevelLearner,
    subgoals: th.Tensor,
    seg_obs: th.Tensor,
    seg_actions: th.Tensor,
    seg_len: th.Tensor,
    next_obs: th.Tensor,
    subgoal_indices: th.Tensor,
    subgoal_low: th.Tensor,
    subgoal_high: th.Tensor,
    n_candidates: int = 10,
    fitness: str = "mean",
    prune_steps: int = 0,
    precision: str = "float32",
) -> CorrectionResult:
    """Pick, per segment, the candidate subgoal that best explains the stored low-level actions.

    ``next_obs`` is the observation that ended the segment (``s_{t+c}``, or the last one of a short
    segment); ``seg_obs[:, 0]`` is ``s_t``. ``prune_steps > 0`` uses the exact branch and bound of
    ``pruned_scores`` (``"mean"`` fitness only); ``precision="bfloat16"`` runs the actor under
    autocast (faster on CPUs with bf16 units and on GPUs; the winner can differ on near-ties).
    """
    if precision not in PRECISIONS:
        raise ValueError(f"correction precision {precision!r} unknown; choose one of {PRECISIONS}")
    start = seg_obs[:, 0].index_select(-1, subgoal_indices)
    end = next_obs.index_select(-1, subgoal_indices)
    cands = candidate_subgoals(subgoals, start, end, subgoal_low, subgoal_high, n_candidates)
    with th.autocast(device_type=seg_obs.device.type, dtype=th.bfloat16, enabled=precision == "bfloat16"):
        if prune_steps > 0 and fitness == "mean":
            scores, _ = pruned_scores(low, cands, seg_obs, seg_actions, seg_len, subgoal_indices, prune_steps)
        else:
            scores = score_candidates(low, cands, seg_obs, seg_actions, seg_len, subgoal_indices, fitness)
    best = scores.float().argmax(dim=1)
    return CorrectionResult(cands[th.arange(cands.shape[0], device=cands.device), best], best)
