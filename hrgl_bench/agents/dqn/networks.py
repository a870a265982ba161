"""Observation specs, observation flattening and the Q-network shared by every DDQN level.

An agent never sees an environment, only a dict of batched arrays. :class:`ObsSpec` names the keys an
agent consumes (a subset of what the env emits, plus vectors the hierarchy appends, such as a subgoal
offset) with their per-row shapes and dtypes. Keys are kept in sorted order, so the flattened layout
does not depend on the order in which an env or wrapper happened to build its dict, and keys the spec
does not name (the MuJoCo variant's ``vehicle``) are ignored.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from math import prod
from typing import Any, Literal

import numpy as np
import torch
from torch import nn

EncoderKind = Literal["mlp", "conv"]
ENCODERS: tuple[str, ...] = ("mlp", "conv")

# Dtypes a replay buffer can store; anything else is almost certainly a wiring bug upstream.
SUPPORTED_DTYPES: tuple[str, ...] = ("uint8", "bool", "float32", "float64", "int32", "int64")


@dataclass(frozen=True)
class KeySpec:
    """One observation entry: its dict key, its shape without the batch dim, its numpy dtype name."""

    name: str
    shape: tuple[int, ...]
    dtype: str

    def __post_init__(self) -> None:
        object.__setattr__(self, "shape", tuple(int(d) for d in self.shape))
        object.__setattr__(self, "dtype", np.dtype(self.dtype).name)
        if self.dtype not in SUPPORTED_DTYPES:
            raise ValueError(f"observation key {self.name!r}: unsupported dtype {self.dtype}")
        if any(d <= 0 for d in self.shape):
            raise ValueError(f"observation key {self.name!r}: shape {self.shape} has an empty dim")

    @property
    def size(self) -> int:
        """Number of scalars one row of this key contributes to the flattened observation."""
        return prod(self.shape)

    @property
    def is_map(self) -> bool:
        """(C, H, W) entries are spatial maps that the conv encoder may convolve."""
        return len(self.shape) == 3

    def describe(self) -> str:
        return f"{self.name}: {self.dtype} {self.shape}"


@dataclass(frozen=True)
class ObsSpec:
    """The observation layout an agent was built for; part of every checkpoint's compatibility check."""

    keys: tuple[KeySpec, ...]

    def __post_init__(self) -> None:
        ordered = tuple(sorted(self.keys, key=lambda k: k.name))
        names = [k.name for k in ordered]
        if not names:
            raise ValueError("an ObsSpec needs at least one key")
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate observation keys in {names}")
        object.__setattr__(self, "keys", ordered)

    @classmethod
    def from_obs(cls, obs: Mapping[str, np.ndarray], keys: Sequence[str] | None = None) -> ObsSpec:
        """Reads the layout off one batched observation; ``keys`` selects the subset to consume."""
        chosen = list(obs) if keys is None else list(keys)
        missing = [k for k in chosen if k not in obs]
        if missing:
            raise KeyError(f"observation has no key(s) {missing}; it has {sorted(obs)}")
        return cls(tuple(KeySpec(k, np.shape(obs[k])[1:], np.asarray(obs[k]).dtype.name) for k in chosen))

    @classmethod
    def from_space(cls, space: Any, keys: Sequence[str] | None = None) -> ObsSpec:
        """Reads the layout off a (single-env) Dict space; anything with ``.spaces[k].shape/.dtype``."""
        spaces = space.spaces
        chosen = list(spaces) if keys is None else list(keys)
        missing = [k for k in chosen if k not in spaces]
        if missing:
            raise KeyError(f"space has no key(s) {missing}; it has {sorted(spaces)}")
        return cls(tuple(KeySpec(k, spaces[k].shape, np.dtype(spaces[k].dtype).name) for k in chosen))

    def with_key(self, name: str, shape: Sequence[int], dtype: str = "float32") -> ObsSpec:
        """A copy with one more entry, for vectors the hierarchy appends (e.g. a subgoal offset)."""
        return ObsSpec((*self.keys, KeySpec(name, tuple(shape), dtype)))

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(k.name for k in self.keys)

    @property
    def flat_dim(self) -> int:
        """Width of :func:`flatten_obs`'s output."""
        return sum(k.size for k in self.keys)

    def __getitem__(self, name: str) -> KeySpec:
        for key in self.keys:
            if key.name == name:
                return key
        raise KeyError(name)

    def describe(self) -> str:
        """One line per key, in flattening order; quoted verbatim in checkpoint mismatch errors."""
        return "; ".join(k.describe() for k in self.keys)

    def differences(self, other: ObsSpec, mine: str = "this", theirs: str = "other") -> list[str]:
        """Human-readable list of what differs, naming the key and the two shapes/dtypes."""
        out: list[str] = []
        theirs_by_name = {k.name: k for k in other.keys}
        for key in self.keys:
            twin = theirs_by_name.get(key.name)
            if twin is None:
                out.append(f"observation key {key.name!r} is in {mine} but not in {theirs}")
                continue
            if key.shape != twin.shape:
                out.append(f"observation key {key.name!r}: shape {key.shape} in {mine}, {twin.shape} in {theirs}")
            if key.dtype != twin.dtype:
                out.append(f"observation key {key.name!r}: dtype {key.dtype} in {mine}, {twin.dtype} in {theirs}")
        own_names = set(self.names)
        out.extend(
            f"observation key {k.name!r} is in {theirs} but not in {mine}"
            for k in other.keys
            if k.name not in own_names
        )
        return out

    def to_dict(self) -> dict[str, list[Any]]:
        """Plain-python form (lists, ints, strings) so checkpoints load with ``weights_only=True``."""
        return {k.name: [list(k.shape), k.dtype] for k in self.keys}

    @classmethod
    def from_dict(cls, data: Mapping[str, Sequence[Any]]) -> ObsSpec:
        return cls(tuple(KeySpec(name, tuple(shape), dtype) for name, (shape, dtype) in data.items()))


ObsLike = Mapping[str, "np.ndarray | torch.Tensor"]


def subset(obs: dict[str, np.ndarray], keys: tuple[str, ...], rows: np.ndarray | None = None) -> dict:
    """The named keys of a batched observation, optionally only some rows (views where possible): what each
    learner of an agent sees of the shared observation."""
    if rows is None:
        return {k: obs[k] for k in keys}
    return {k: obs[k][rows] for k in keys}


def _as_tensor(value: np.ndarray | torch.Tensor) -> torch.Tensor:
    if isinstance(value, torch.Tensor):
        return value
    array = np.asarray(value)
    # from_numpy shares memory, but torch refuses (with a warning) to alias read-only or
    # non-contiguous arrays; only those pay for a copy.
    if not array.flags.writeable or not array.flags.c_contiguous:
        array = np.array(array, order="C")
    return torch.from_numpy(array)


def flatten_obs(obs: ObsLike, spec: ObsSpec, device: torch.device | str | None = None) -> torch.Tensor:
    """Concatenates the spec's keys, each flattened per row, into one float32 (N, spec.flat_dim) tensor.

    Accepts numpy arrays (env output) and torch tensors (replay samples). uint8/bool maps are shipped
    as they are and converted to float in torch, so a batch of 17x17 crops moves a quarter of the
    bytes a float copy would. Keys the spec does not name are ignored.
    """
    parts: list[torch.Tensor] = []
    rows: int | None = None
    for key in spec.keys:
        if key.name not in obs:
            raise KeyError(f"observation lacks key {key.name!r} required by spec [{spec.describe()}]")
        tensor = _as_tensor(obs[key.name])
        if tuple(tensor.shape[1:]) != key.shape:
            raise ValueError(
                f"observation key {key.name!r}: expected per-row shape {key.shape}, "
                f"got batch shape {tuple(tensor.shape)}"
            )
        if rows is None:
            rows = tensor.shape[0]
        elif tensor.shape[0] != rows:
            raise ValueError(f"observation key {key.name!r} has {tensor.shape[0]} rows, others {rows}")
        # Only real moves and casts: a no-op .to() still costs a dispatch, ~20 per update.
        if device is not None and tensor.device != torch.device(device):
            tensor = tensor.to(device, non_blocking=True)
        flat = tensor.reshape(tensor.shape[0], -1)
        parts.append(flat if flat.dtype == torch.float32 else flat.to(torch.float32))
    return parts[0] if len(parts) == 1 else torch.cat(parts, dim=1)


def build_mlp(in_dim: int, hidden_sizes: Sequence[int], out_dim: int) -> nn.Sequential:
    """A ReLU MLP with a linear output layer (Q-heads, the adjacency network, RND)."""
    layers: list[nn.Module] = []
    width = in_dim
    for hidden in hidden_sizes:
        layers += [nn.Linear(width, hidden), nn.ReLU()]
        width = hidden
    layers.append(nn.Linear(width, out_dim))
    return nn.Sequential(*layers)


def _conv_stack(in_channels: int, channels: Sequence[int]) -> nn.Sequential:
    """3x3 'same' convolutions; all but the first halve the resolution so a 17x17 crop stays cheap."""
    layers: list[nn.Module] = []
    width = in_channels
    for i, out in enumerate(channels):
        layers += [nn.Conv2d(width, out, kernel_size=3, stride=1 if i == 0 else 2, padding=1), nn.ReLU()]
        width = out
    layers.append(nn.Flatten())
    return nn.Sequential(*layers)


class QNetwork(nn.Module):
    """Q(s, .) over a flattened multi-scale observation.

    ``encoder="mlp"`` feeds the flat vector straight to the MLP (what the paper uses). ``"conv"``
    first un-flattens every (C, H, W) key and runs it through its own small conv stack (local and
    global maps live at different scales, so they do not share filters); vector keys pass through.
    Both take the same flat input, so replay, acting and checkpoints do not depend on the encoder.
    """

    def __init__(
        self,
        spec: ObsSpec,
        num_actions: int,
        hidden_sizes: Sequence[int] = (256, 256),
        encoder: EncoderKind = "mlp",
        conv_channels: Sequence[int] = (16, 32),
    ) -> None:
        super().__init__()
        if encoder not in ENCODERS:
            raise ValueError(f"encoder must be one of {ENCODERS}, got {encoder!r}")
        if num_actions < 1:
            raise ValueError(f"num_actions must be >= 1, got {num_actions}")
        self.spec = spec
        self.num_actions = num_actions
        self.encoder = encoder
        # Column ranges of each key inside the flat vector, in spec order.
        self._slices: list[tuple[KeySpec, int, int]] = []
        start = 0
        for key in spec.keys:
            self._slices.append((key, start, start + key.size))
            start += key.size
        self.convs = nn.ModuleDict()
        feature_dim = spec.flat_dim
        if encoder == "conv":
            if not conv_channels:
                raise ValueError("conv encoder needs at least one conv layer")
            feature_dim = 0
            for key in spec.keys:
                if key.is_map:
                    stack = _conv_stack(key.shape[0], conv_channels)
                    self.convs[key.name] = stack
                    with torch.no_grad():
                        feature_dim += stack(torch.zeros(1, *key.shape)).shape[1]
                else:
                    feature_dim += key.size
        self.head = build_mlp(feature_dim, hidden_sizes, num_actions)

    def forward(self, flat_obs: torch.Tensor) -> torch.Tensor:
        """(N, spec.flat_dim) float32 -> (N, num_actions) Q-values."""
        if self.encoder == "mlp":
            return self.head(flat_obs)
        features = []
        for key, start, stop in self._slices:
            segment = flat_obs[:, start:stop]
            if key.name in self.convs:
                segment = self.convs[key.name](segment.reshape(-1, *key.shape))
            features.append(segment)
        return self.head(torch.cat(features, dim=1))
