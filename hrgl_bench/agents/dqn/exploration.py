"""Batched action selection from Q-values: greedy, epsilon-greedy and Boltzmann (softmax).

Every function takes a (N, A) Q tensor and picks N actions in one call. Randomness comes only from
the ``torch.Generator`` passed in, so a seeded agent acts identically run after run regardless of
what else touches the global RNG. An optional (N, A) boolean ``mask`` marks valid actions; invalid
ones get exactly zero probability under every strategy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

MaskLike = np.ndarray | torch.Tensor | None


def as_mask(mask: MaskLike, q: torch.Tensor) -> torch.Tensor | None:
    """Validates a mask against Q's shape and returns it as a bool tensor on Q's device."""
    if mask is None:
        return None
    tensor = mask if isinstance(mask, torch.Tensor) else torch.from_numpy(np.asarray(mask, dtype=bool))
    tensor = tensor.to(device=q.device, dtype=torch.bool)
    if tensor.shape != q.shape:
        raise ValueError(f"action mask shape {tuple(tensor.shape)} does not match Q shape {tuple(q.shape)}")
    if not bool(tensor.any(dim=1).all()):
        rows = torch.nonzero(~tensor.any(dim=1)).flatten().tolist()
        raise ValueError(f"action mask leaves no valid action in row(s) {rows}")
    return tensor


def _masked(q: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    return q if mask is None else q.masked_fill(~mask, float("-inf"))


def greedy_actions(q: torch.Tensor, mask: MaskLike = None) -> torch.Tensor:
    """argmax over valid actions; ties go to the lowest index."""
    return _masked(q, as_mask(mask, q)).argmax(dim=1)


def boltzmann_probs(q: torch.Tensor, temperature: float, mask: MaskLike = None) -> torch.Tensor:
    """softmax(Q / T) over valid actions (masked entries are exactly 0)."""
    if temperature <= 0:
        raise ValueError(f"temperature must be > 0, got {temperature}")
    return torch.softmax(_masked(q, as_mask(mask, q)) / temperature, dim=1)


def sample_categorical(probs: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """One draw per row by inverse CDF with a single uniform per row.

    ``searchsorted(..., right=True)`` returns the first index whose CDF exceeds u; a zero-probability
    action never has a CDF strictly above its predecessor's, so it can never be that index. Scaling
    u by the row total keeps rounding in the CDF from pushing u past the last valid action.
    """
    cdf = probs.cumsum(dim=1)
    u = torch.rand(probs.shape[0], 1, generator=generator, device=probs.device, dtype=probs.dtype)
    picks = torch.searchsorted(cdf, u * cdf[:, -1:], right=True).squeeze(1)
    return picks.clamp_(max=probs.shape[1] - 1)


def boltzmann_actions(
    q: torch.Tensor,
    temperature: float,
    generator: torch.Generator,
    mask: MaskLike = None,
) -> torch.Tensor:
    """Samples a ~ softmax(Q / T) per row (uavSim explores this way with T = 0.1)."""
    return sample_categorical(boltzmann_probs(q, temperature, mask), generator)


def epsilon_greedy_actions(
    q: torch.Tensor,
    epsilon: float,
    generator: torch.Generator,
    mask: MaskLike = None,
) -> torch.Tensor:
    """With probability epsilon a uniformly random valid action, otherwise the greedy one.

    Both the coin flips and the random actions are drawn for every row, so the generator advances
    by the same amount whatever epsilon is; runs with different schedules stay comparable.
    """
    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"epsilon must be in [0, 1], got {epsilon}")
    valid = as_mask(mask, q)
    greedy = _masked(q, valid).argmax(dim=1)
    uniform = torch.ones_like(q) if valid is None else valid.to(q.dtype)
    random = sample_categorical(uniform / uniform.sum(dim=1, keepdim=True), generator)
    explore = torch.rand(q.shape[0], generator=generator, device=q.device) < epsilon
    return torch.where(explore, random, greedy)


@dataclass(frozen=True)
class LinearSchedule:
    """``start`` at step 0, moving linearly to ``end`` at ``duration`` steps, then held at ``end``."""

    start: float
    end: float
    duration: int

    def __post_init__(self) -> None:
        if self.duration < 0:
            raise ValueError(f"duration must be >= 0, got {self.duration}")

    def __call__(self, step: int) -> float:
        if self.duration == 0 or step >= self.duration:
            return self.end
        fraction = max(step, 0) / self.duration
        return self.start + fraction * (self.end - self.start)
