"""HIRO's off-policy correction: relabel each sampled high-level subgoal with the candidate that makes
the *current* low-level policy most likely to have produced the stored low-level actions.

Candidates (Nachum et al. 2018, sec. 3.3 and app. C.3; the official ``sample_best_meta_actions``):
the stored subgoal, ``s_{t+c} - s_t`` and ``n_candidates - 2`` Gaussian draws around it with std
``0.5 x half-range``, all clipped to the subgoal box. Each candidate ``g`` is carried through the
segment with the multi-step transition ``g_{t+i} = g + s_t - s_{t+i}`` and scored over the segment's
real steps (padding past ``seg_len`` is masked) in one batched pass over batch x candidates x c.

The correction reads a sample of stored segments (``SegmentSample``: the high-level buffer's samples are
one), asks the policy's ``LowInputLayout`` how the low level reads a stored state (its observation part,
its subgoal dims, zeroed dims) and asks the low-level learner for its actor's layers and per-row fitness
(``LevelLearner.actor_layers``, ``fitness_from_features``); it knows neither the network nor the input order.

Fitness:
* ``"mean"``: ``-sum_i ||a_i - mu(s_i, g_i)||^2`` in the scaled action box, i.e. the squared error
  divided by the squared half-range, as in HIRO's code (and SHIRO's, also for SAC levels).
* ``"log_prob"``: the SAC low level's log-likelihood of the stored actions (pre-tanh Gaussian; the
  tanh Jacobian does not depend on the candidate, so it is dropped). This is the maximum-likelihood
  reading of the paper's criterion for a stochastic policy and our default for a SAC low level.

"SAC" here is the SAC family: SAC, CrossQ and TQC low levels have SAC's actor. The actor is scored in eval
mode (a CrossQ actor's BatchRenorm layers then apply their running statistics and leave them untouched).
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import torch as th
from torch import nn
from torch.nn import functional as F

from sb3_shiro.hsac.policies import LowInputLayout
from sb3_shiro.learners.base import LevelLearner

FITNESSES = ("mean", "log_prob")
PRECISIONS = ("float32", "bfloat16")
#: relative gap between the best two bf16 scores below which they are re-scored in float32
RESCORE_MARGIN = 0.01
#: (segment, candidate, step) rows scored per block on a CPU: ~1000 rows of 300-wide activations fit in
#: L2, where float32 matmuls run 1.6x and bf16 ones 1.1x faster than on 10,000 rows at once
CPU_CHUNK_ROWS = 1000


class Segments(Protocol):
    """Stored segments: high-level states ``seg_obs`` ``(B, c, d)``, scaled low-level actions ``seg_actions``
    ``(B, c, A)`` and real lengths ``seg_len`` ``(B,)`` (rows past a length are padding)."""

    seg_obs: th.Tensor
    seg_actions: th.Tensor
    seg_len: th.Tensor


class SegmentSample(Segments, Protocol):
    """``Segments`` with their stored subgoals ``(B, k)`` and the states that ended them ``next_obs`` ``(B, d)``
    (the high-level buffer's samples, ``HighLevelSamples``)."""

    subgoals: th.Tensor
    next_obs: th.Tensor


class SegmentRows(NamedTuple):
    """``Segments`` built from tensors (a subset of a sample's rows)."""

    seg_obs: th.Tensor
    seg_actions: th.Tensor
    seg_len: th.Tensor


class CorrectionResult(NamedTuple):
    """The relabelled subgoals (absolute units) and which candidate won (0 = the stored one)."""

    subgoals: th.Tensor
    best_index: th.Tensor


def resolve_precision(precision: str, device: th.device) -> str:
    """``"auto"``: bfloat16 scoring on GPUs and on CPUs with native bf16 units, float32 elsewhere."""
    if precision == "auto":
        if device.type == "cuda":
            return "bfloat16"
        return "bfloat16" if device.type == "cpu" and _cpu_has_bf16() else "float32"
    if precision not in PRECISIONS:
        raise ValueError(f"correction_precision {precision!r} unknown; choose 'auto' or one of {PRECISIONS}")
    return precision


def _cpu_has_bf16() -> bool:
    try:
        with open("/proc/cpuinfo") as f:
            flags = f.read()
    except OSError:
        return False
    return "avx512_bf16" in flags or "amx_bf16" in flags


def resolve_fitness(fitness: str, low: LevelLearner, mode_action: bool = False) -> str:
    """``"auto"`` means the log-likelihood for a SAC-family (SAC, CrossQ, TQC) low level and the mean-action
    error for TD3, or with ``mode_action`` for every kind (SHIRO's code scores its SAC low level so)."""
    soft = low.family == "sac"
    if fitness == "auto":
        return "log_prob" if soft and not mode_action else "mean"
    if fitness not in FITNESSES:
        raise ValueError(f"correction_fitness {fitness!r} unknown; choose 'auto' or one of {FITNESSES}")
    if fitness == "log_prob" and not soft:
        raise ValueError(
            "correction_fitness 'log_prob' needs a SAC, CrossQ or TQC low level; a TD3 low level has no likelihood"
        )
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


def first_layer_parts(
    first: nn.Linear, layout: LowInputLayout, candidates: th.Tensor, seg_obs: th.Tensor
) -> tuple[th.Tensor, th.Tensor]:
    """The low-level actor's first layer on every (segment, candidate, step) input, in two parts.

    Its input is ``[s_i, g + s_0 - s_i]``, so ``W [s_i, g_i] + b = (W_s s_i + W_g (s_0 - s_i) + b) + W_g g``:
    a ``(B, c, H)`` part per step and a ``(B, K, H)`` part per candidate, which broadcast to the
    ``(B, K, c, H)`` pre-activations at the cost of one addition instead of a matmul per row.
    The layout's zeroed dims are zeroed in ``s_i``, not in the goal drift.
    """
    w_obs, w_goal = layout.split_weight(first.weight)
    sub = layout.subgoal_values(seg_obs)
    per_step = F.linear(layout.observation(seg_obs), w_obs, first.bias) + F.linear(sub[:, :1] - sub, w_goal)
    return per_step, F.linear(candidates, w_goal)


def step_scores(
    low: LevelLearner, layout: LowInputLayout, candidates: th.Tensor, segments: Segments, fitness: str
) -> th.Tensor:
    """Fitness ``(B, K, c)`` of every candidate at every step, zero past each segment's ``seg_len``.

    The actor's first layer, where it is a linear layer, is split (``first_layer_parts``) and the rest of
    the network runs over blocks of ``CPU_CHUNK_ROWS`` rows on a CPU (all rows at once elsewhere), so that a
    block's activations stay in cache; the float32 result equals scoring the concatenated inputs row by row.
    The actor runs in the learner's scoring (eval) mode.
    """
    with low.scoring():
        return _step_scores(low, layout, candidates, segments, fitness)


def _step_scores(
    low: LevelLearner, layout: LowInputLayout, candidates: th.Tensor, segments: Segments, fitness: str
) -> th.Tensor:
    seg_obs, seg_len = segments.seg_obs, segments.seg_len
    batch, n_cand, _ = candidates.shape
    c = seg_obs.shape[1]
    first, rest = low.actor_layers()
    if first is not None:
        per_step_pre, per_cand_pre = first_layer_parts(first, layout, candidates, seg_obs)
    else:
        # the network reads the concatenated inputs: it has no hidden layer, or its first layer is not linear
        # (CrossQ's BatchRenorm: in eval mode a per-feature affine map, which broadcasts over the extra dims)
        goals = segment_goals(candidates, layout.subgoal_values(seg_obs))  # (B, K, c, k)
        inputs = layout.state_input(seg_obs.unsqueeze(1).expand(-1, n_cand, -1, -1), goals)
    targets = low.fitness_targets(segments.seg_actions, fitness)  # (B, c, A)
    # rows per block (all at once off a CPU): the block size changes the speed, not the scores (beyond rounding)
    step = batch if seg_obs.device.type != "cpu" else max(1, CPU_CHUNK_ROWS // (n_cand * c))  # pragma: no mutate: speed only
    blocks = []
    for s in range(0, batch, step):
        e = min(s + step, batch)
        if first is not None:
            features = rest(per_cand_pre[s:e].unsqueeze(2) + per_step_pre[s:e].unsqueeze(1))
        else:
            features = rest(inputs[s:e])
        # targets broadcast over candidates
        blocks.append(low.fitness_from_features(features, targets[s:e].unsqueeze(1), fitness))
    scores = th.cat(blocks)
    mask = th.arange(c, device=seg_len.device).unsqueeze(0) < seg_len.unsqueeze(1)  # (B, c)
    return scores * mask.unsqueeze(1)  # (the bool mask takes the scores' dtype)


def score_candidates(
    low: LevelLearner, layout: LowInputLayout, candidates: th.Tensor, segments: Segments, fitness: str
) -> th.Tensor:
    """Fitness ``(B, K)`` of every candidate, summed over each segment's real steps."""
    return step_scores(low, layout, candidates, segments, fitness).sum(-1)


def fast_scores(
    low: LevelLearner,
    layout: LowInputLayout,
    candidates: th.Tensor,
    segments: Segments,
    fitness: str,
    margin: float = RESCORE_MARGIN,
) -> tuple[th.Tensor, th.Tensor]:
    """Winner per segment from bfloat16 scores, re-checked in float32 where bf16 cannot tell.

    All candidates are scored under bfloat16 autocast (about 3x faster than float32 on CPUs with
    bf16 units, and on GPUs). Where the best two bf16 scores lie within ``margin`` (relative) of each
    other, the top two are re-scored in float32 and the better one wins. Returns the winning index
    ``(B,)`` and the mask of re-scored segments.
    """
    with th.autocast(device_type=segments.seg_obs.device.type, dtype=th.bfloat16):
        approx = score_candidates(low, layout, candidates, segments, fitness)
    top2 = approx.topk(2)  # over the last dim: the candidates
    best = top2.indices[:, 0].clone()
    gap = top2.values[:, 0] - top2.values[:, 1]
    close = gap <= margin * top2.values[:, 0].abs().clamp_min(1e-3)
    if close.any():
        rows = close.nonzero(as_tuple=True)[0]
        pair = top2.indices[rows]  # (n, 2)
        k = candidates.shape[-1]
        pair_cands = candidates[rows].gather(1, pair.unsqueeze(-1).expand(-1, -1, k))
        some = SegmentRows(segments.seg_obs[rows], segments.seg_actions[rows], segments.seg_len[rows])
        exact = score_candidates(low, layout, pair_cands, some, fitness)
        best[rows] = pair.gather(1, exact.argmax(1, keepdim=True)).squeeze(1)
    return best, close


@th.no_grad()
def relabel_subgoals(
    low: LevelLearner,
    layout: LowInputLayout,
    sample: SegmentSample,
    bounds: tuple[th.Tensor, th.Tensor],
    n_candidates: int = 10,
    fitness: str = "mean",
    precision: str = "float32",
) -> CorrectionResult:
    """Pick, per segment of ``sample``, the candidate subgoal that best explains the stored low-level actions.

    ``layout`` is the policy's ``low_layout`` and ``bounds`` its subgoal box ``(low, high)``. ``sample.next_obs``
    is the state that ended each segment (``s_{t+c}``, or the last one of a short segment);
    ``seg_obs[:, 0]`` is ``s_t``. ``precision="bfloat16"`` scores with ``fast_scores`` (bf16 with a float32
    re-check of near-ties), ``"float32"`` scores every row in float32, ``"auto"`` as ``resolve_precision``
    decides.
    """
    precision = resolve_precision(precision, sample.seg_obs.device)
    start = layout.subgoal_values(sample.seg_obs[:, 0])
    end = layout.subgoal_values(sample.next_obs)
    cands = candidate_subgoals(sample.subgoals, start, end, *bounds, n_candidates)
    if precision == "bfloat16":
        best, _ = fast_scores(low, layout, cands, sample, fitness)
    else:
        best = score_candidates(low, layout, cands, sample, fitness).argmax(dim=1)
    return CorrectionResult(th.take_along_dim(cands, best[:, None, None], dim=1)[:, 0], best)
