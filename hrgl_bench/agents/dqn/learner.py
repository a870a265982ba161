"""Double DQN with soft target updates, the learner behind every level of the HRL/ACHMP/HRGL agents.

The agent owns its networks, optimiser, replay buffer and random generators, so a high and a low
level in one process never share RNG streams and a checkpoint of one agent is a complete record of
it. Typical use, for N vector envs::

    agent = DoubleDQN(ObsSpec.from_obs(obs, keys=("local", "global", "battery")), 5, DQNConfig())
    actions = agent.act(obs, explore=True)
    agent.observe(obs, actions, reward, next_obs, terminated)
    metrics = agent.maybe_update()          # runs whatever updates the schedule says are due

Hierarchies add their own objectives through ``extra_loss_fn(batch, q_online) -> (loss, metrics)``,
which is added to the TD loss before the single backward pass of each update.
"""

from __future__ import annotations

import copy
import dataclasses
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import torch
import torch.nn.functional as F

from hrgl_bench.agents.dqn.exploration import (
    LinearSchedule,
    MaskLike,
    boltzmann_actions,
    epsilon_greedy_actions,
    greedy_actions,
)
from hrgl_bench.agents.dqn.networks import ENCODERS, EncoderKind, ObsLike, ObsSpec, QNetwork, flatten_obs
from hrgl_bench.agents.dqn.replay import Batch, ReplayBuffer
from hrgl_bench.typed import check_fields

LossKind = Literal["huber", "mse"]
ExplorationKind = Literal["boltzmann", "epsilon", "greedy"]
LOSSES: tuple[str, ...] = ("huber", "mse")
EXPLORATIONS: tuple[str, ...] = ("boltzmann", "epsilon", "greedy")

ExtraLossFn = Callable[[Batch, torch.Tensor], tuple[torch.Tensor, Mapping[str, Any]]]
ArgmaxBiasFn = Callable[[Batch], "torch.Tensor | None"]
"""(B, A) scores added to Q_online(s', .) before the Double-DQN target's argmax (None: no bias): a penalty that
shapes which action the policy takes in s' without entering the value estimate itself."""
"""``(batch, q_online (B, A) with grad) -> (scalar loss added to L_TD, metrics to report)``."""


def _param(default: Any, doc: str) -> Any:
    """A dataclass field carrying its own help text (read by ``DQNConfig.help()`` and CLIs)."""
    return field(default=default, metadata={"help": doc})


@dataclass(frozen=True)
class DQNConfig:
    """Hyperparameters of one Double-DQN learner. Defaults follow uavSim's DDQN where that fits."""

    lr: float = _param(
        1e-4,
        "Adam learning rate. uavSim uses 3e-5 over 2e6 steps; 1e-4 suits budgets of a few 1e5 steps.",
    )
    gamma: float = _param(0.95, "Discount per env step (uavSim: 0.95). SMDP transitions use gamma**k.")
    tau: float = _param(0.005, "Soft target update rate: target <- (1 - tau) target + tau online.")
    batch_size: int = _param(128, "Transitions per gradient update.")
    buffer_size: int = _param(50_000, "Replay capacity in transitions (uavSim: 50k).")
    loss: LossKind = _param("huber", "TD loss: 'huber' (robust to the -150 crash reward) or 'mse'.")
    huber_delta: float = _param(1.0, "Huber loss threshold between the quadratic and linear parts.")
    grad_clip_norm: float | None = _param(10.0, "Clip the global gradient norm to this; None disables.")
    amsgrad: bool = _param(True, "Use Adam's AMSGrad variant (uavSim does).")
    hidden_sizes: tuple[int, ...] = _param((256, 256), "Widths of the Q-network's hidden layers.")
    encoder: EncoderKind = _param("mlp", "'mlp' flattens every key (as the paper); 'conv' convolves map keys first.")
    conv_channels: tuple[int, ...] = _param((16, 32), "Channels of the conv encoder's 3x3 layers.")
    exploration: ExplorationKind = _param(
        "boltzmann", "Acting when explore=True: 'boltzmann' (uavSim), 'epsilon' or 'greedy'."
    )
    temperature: float = _param(0.1, "Boltzmann temperature T in softmax(Q / T) (uavSim: 0.1).")
    epsilon_start: float = _param(1.0, "Epsilon-greedy: epsilon at env step 0.")
    epsilon_end: float = _param(0.05, "Epsilon-greedy: final epsilon.")
    epsilon_decay_steps: int = _param(100_000, "Epsilon-greedy: env steps over which epsilon decays linearly.")
    learning_starts: int = _param(1_000, "Env transitions stored before the first gradient update.")
    train_every: int = _param(4, "Env transitions per training round (counted over all N envs).")
    updates_per_train: int = _param(1, "Gradient updates per training round.")
    seed: int = _param(0, "Seeds network init, exploration and replay sampling (each its own stream).")

    def __post_init__(self) -> None:
        # Types first (lists from JSON/CLI become tuples, so configs compare and hash), then ranges.
        check_fields(self)
        checks = {
            "lr must be > 0": self.lr > 0,
            "gamma must be in (0, 1]": 0 < self.gamma <= 1,
            "tau must be in (0, 1]": 0 < self.tau <= 1,
            "batch_size must be >= 1": self.batch_size >= 1,
            "buffer_size must be >= 1": self.buffer_size >= 1,
            f"loss must be one of {LOSSES}": self.loss in LOSSES,
            "huber_delta must be > 0": self.huber_delta > 0,
            "grad_clip_norm must be > 0 or None": self.grad_clip_norm is None or self.grad_clip_norm > 0,
            "hidden_sizes must be positive": all(h > 0 for h in self.hidden_sizes),
            f"encoder must be one of {ENCODERS}": self.encoder in ENCODERS,
            f"exploration must be one of {EXPLORATIONS}": self.exploration in EXPLORATIONS,
            "temperature must be > 0": self.temperature > 0,
            "epsilons must be in [0, 1]": 0 <= self.epsilon_end <= 1 and 0 <= self.epsilon_start <= 1,
            "epsilon_decay_steps must be >= 0": self.epsilon_decay_steps >= 0,
            "learning_starts must be >= 1": self.learning_starts >= 1,
            "train_every must be >= 1": self.train_every >= 1,
            "updates_per_train must be >= 0": self.updates_per_train >= 0,
        }
        failed = [message for message, ok in checks.items() if not ok]
        if failed:
            raise ValueError("invalid DQNConfig: " + "; ".join(failed))

    @classmethod
    def help(cls) -> dict[str, str]:
        """Field name -> help text, e.g. for building argparse options."""
        return {f.name: f.metadata["help"] for f in dataclasses.fields(cls)}

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _derived_seeds(seed: int, count: int) -> list[int]:
    """Independent child seeds, so init, exploration and sampling are separate streams."""
    return [int(s.generate_state(1, np.uint64)[0] >> 1) for s in np.random.SeedSequence(seed).spawn(count)]


class DoubleDQN:
    """Double DQN (online net picks the next action, target net values it) over a dict observation."""

    def __init__(
        self,
        spec: ObsSpec,
        num_actions: int,
        config: DQNConfig | None = None,
        device: torch.device | str = "cpu",
    ) -> None:
        self.spec = spec
        self.num_actions = int(num_actions)
        self.config = config if config is not None else DQNConfig()
        self.device = torch.device(device)
        init_seed, explore_seed, sample_seed = _derived_seeds(self.config.seed, 3)
        # Build on CPU inside a forked RNG: init is a function of the seed alone and the caller's
        # global torch RNG is left untouched (two agents in one process do not perturb each other).
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(init_seed)
            online = QNetwork(
                spec, self.num_actions, self.config.hidden_sizes, self.config.encoder, self.config.conv_channels
            )
        self.online = online.to(self.device)
        self.target = copy.deepcopy(self.online).requires_grad_(False)
        # The fused kernel makes one pass over the parameters instead of ~9; on one CPU thread that
        # saves ~1.8 ms per update at 1339 -> 256 -> 256, a quarter of the unfused update.
        self.optimizer = torch.optim.Adam(
            self.online.parameters(),
            lr=self.config.lr,
            amsgrad=self.config.amsgrad,
            fused=self.device.type in ("cpu", "cuda"),
        )
        self.replay = ReplayBuffer(spec, self.config.buffer_size, self.num_actions)
        self.explore_generator = torch.Generator(device=self.device).manual_seed(explore_seed)
        self.sample_rng = np.random.default_rng(sample_seed)
        self.epsilon_schedule = LinearSchedule(
            self.config.epsilon_start, self.config.epsilon_end, self.config.epsilon_decay_steps
        )
        self.env_steps = 0  # transitions passed to observe(), over all envs
        self.updates = 0  # gradient updates performed
        self.update_seconds = 0.0  # wall time inside maybe_update's updates (sampling included): the update path
        self._online_params = list(self.online.parameters())
        self._target_params = list(self.target.parameters())
        # Training rounds already accounted for; starting at learning_starts' round means the first
        # round fires at the first train_every boundary after learning starts, not a burst of backlog.
        self._train_rounds = self.config.learning_starts // self.config.train_every

    # ---------------------------------------------------------------- acting

    @property
    def epsilon(self) -> float:
        """Current epsilon of the epsilon-greedy schedule (a function of env_steps)."""
        return self.epsilon_schedule(self.env_steps)

    def q_values(self, obs: ObsLike, target: bool = False) -> torch.Tensor:
        """(N, A) Q-values without grad (no_grad, not inference mode, so callers may mix them into
        autograd graphs as constants)."""
        net = self.target if target else self.online
        with torch.no_grad():
            return net(flatten_obs(obs, self.spec, self.device))

    def act(self, obs: ObsLike, explore: bool, mask: MaskLike = None, bias: np.ndarray | None = None) -> np.ndarray:
        """One int64 action per env row from a single forward pass.

        ``explore=False`` is greedy (evaluation); otherwise the configured strategy. ``mask`` (N, A)
        bool marks valid actions. ``bias`` (N, A) is added to Q before the strategy picks (a selection penalty).
        """
        with torch.inference_mode():
            q = self.online(flatten_obs(obs, self.spec, self.device))
            if bias is not None:
                q = q + torch.as_tensor(bias, dtype=q.dtype, device=q.device)
            kind = self.config.exploration if explore else "greedy"
            if kind == "boltzmann":
                actions = boltzmann_actions(q, self.config.temperature, self.explore_generator, mask)
            elif kind == "epsilon":
                actions = epsilon_greedy_actions(q, self.epsilon, self.explore_generator, mask)
            else:
                actions = greedy_actions(q, mask)
        return actions.cpu().numpy()

    # ---------------------------------------------------------------- storing and scheduling

    def observe(
        self,
        obs: Mapping[str, np.ndarray],
        action: np.ndarray,
        reward: np.ndarray,
        next_obs: Mapping[str, np.ndarray],
        done: np.ndarray,
        discount: np.ndarray | float | None = None,
        *,
        next_mask: np.ndarray | None = None,
        env_steps: int | None = None,
    ) -> None:
        """Stores N transitions and advances the env-step counter by ``env_steps`` (default N).

        ``done`` must be termination only (not time-limit truncation). ``discount`` defaults to
        gamma; an SMDP transition that lasted k steps passes ``gamma ** k``. ``next_mask`` (N, A) bool
        are the actions allowed in each next state: the target's argmax is taken over those only.
        Transitions that are not new experience (hindsight relabels) pass ``env_steps=0``, so the
        schedules that count env steps (``learning_starts``, ``train_every``, epsilon) see real steps only.
        """
        self.replay.add_batch(obs, action, reward, next_obs, done, self.config.gamma if discount is None else discount,
                              next_mask)
        self.env_steps += int(np.shape(action)[0]) if env_steps is None else int(env_steps)

    def updates_due(self) -> int:
        """Gradient updates the schedule owes now (train_every counts transitions, not calls)."""
        if self.env_steps < self.config.learning_starts:
            return 0
        rounds = self.env_steps // self.config.train_every - self._train_rounds
        return max(rounds, 0) * self.config.updates_per_train

    def maybe_update(self, extra_loss_fn: ExtraLossFn | None = None,
                     argmax_bias_fn: ArgmaxBiasFn | None = None) -> dict[str, float] | None:
        """Runs the due updates; returns their metrics averaged, or None when nothing was due."""
        due = self.updates_due()
        if self.env_steps >= self.config.learning_starts:
            self._train_rounds = max(self._train_rounds, self.env_steps // self.config.train_every)
        if due == 0:
            return None
        start = time.perf_counter()
        history = [self.update(self.sample_batch(), extra_loss_fn, argmax_bias_fn) for _ in range(due)]
        self.update_seconds += time.perf_counter() - start
        # An extra loss may report a metric on some updates only (e.g. when a batch holds no landmark).
        keys = dict.fromkeys(key for m in history for key in m)
        averaged = {key: float(np.mean([m[key] for m in history if key in m])) for key in keys}
        averaged["updates"] = float(due)
        return averaged

    def sample_batch(self, batch_size: int | None = None) -> Batch:
        """A uniform replay minibatch drawn from the agent's own sampling generator."""
        batch = self.replay.sample(batch_size or self.config.batch_size, self.sample_rng)
        return batch if self.device.type == "cpu" else batch.to(self.device)

    # ---------------------------------------------------------------- learning

    def td_target(self, batch: Batch, argmax_bias: torch.Tensor | None = None) -> torch.Tensor:
        """r + discount * (1 - done) * Q_target(s', argmax_a Q_online(s', a)), without grad; the argmax
        runs over the actions allowed in s' (``batch.next_mask``), the ones the policy could take there, with
        ``argmax_bias`` (B, A) added to Q_online for the choice only."""
        with torch.no_grad():
            next_x = flatten_obs(batch.next_obs, self.spec, self.device)
            next_q = self.online(next_x)
            if argmax_bias is not None:
                next_q = next_q + argmax_bias.to(next_q.device, next_q.dtype)
            if batch.next_mask is not None:
                next_q = next_q.masked_fill(~batch.next_mask, float("-inf"))
            best = next_q.argmax(dim=1, keepdim=True)
            next_value = self.target(next_x).gather(1, best).squeeze(1)
            return batch.reward + batch.discount * (1.0 - batch.done) * next_value

    def _td_loss(self, predicted: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        if self.config.loss == "huber":
            return F.huber_loss(predicted, target, delta=self.config.huber_delta)
        return F.mse_loss(predicted, target)

    def update(self, batch: Batch, extra_loss_fn: ExtraLossFn | None = None,
               argmax_bias_fn: ArgmaxBiasFn | None = None) -> dict[str, float]:
        """One gradient step on L_TD (+ the extra loss), then a soft target update."""
        q_all = self.online(flatten_obs(batch.obs, self.spec, self.device))
        q_taken = q_all.gather(1, batch.action.to(self.device).view(-1, 1)).squeeze(1)
        target = self.td_target(batch, None if argmax_bias_fn is None else argmax_bias_fn(batch))
        td_loss = self._td_loss(q_taken, target)
        total = td_loss
        extra_metrics: Mapping[str, Any] = {}
        if extra_loss_fn is not None:
            extra_loss, extra_metrics = extra_loss_fn(batch, q_all)
            total = td_loss + extra_loss
        self.optimizer.zero_grad(set_to_none=True)
        total.backward()
        # With clipping off, an infinite max norm still reports the norm and scales grads by exactly 1.
        max_norm = self.config.grad_clip_norm if self.config.grad_clip_norm is not None else float("inf")
        grad_norm = torch.nn.utils.clip_grad_norm_(self.online.parameters(), max_norm)
        self.optimizer.step()
        self.soft_update_target()
        self.updates += 1
        metrics = {
            "loss_td": td_loss.item(),
            "loss_total": total.item(),
            "q_mean": q_taken.detach().mean().item(),
            "target_mean": target.mean().item(),
            "grad_norm": grad_norm.item(),
        }
        metrics.update({key: float(value) for key, value in extra_metrics.items()})
        return metrics

    def soft_update_target(self, tau: float | None = None) -> None:
        """target <- target + tau (online - target), i.e. (1 - tau) target + tau online."""
        rate = self.config.tau if tau is None else tau
        with torch.no_grad():
            # One fused pass over all parameters instead of one lerp per tensor.
            torch._foreach_lerp_(self._target_params, self._online_params, rate)

    # ---------------------------------------------------------------- state

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue bit-exactly, except the replay buffer (see ``self.replay``)."""
        return {
            "online": self.online.state_dict(),
            "target": self.target.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "env_steps": self.env_steps,
            "updates": self.updates,
            "train_rounds": self._train_rounds,
            "explore_generator": self.explore_generator.get_state(),
            "sample_rng": self.sample_rng.bit_generator.state,
        }

    def load_weights(self, state: Mapping[str, Any]) -> None:
        """Start from another learner's networks and optimiser state (pretraining), keeping this learner's own
        counters and random streams, so its schedules start from zero."""
        self.online.load_state_dict(state["online"])
        self.target.load_state_dict(state["target"])
        self.optimizer.load_state_dict(state["optimizer"])

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.online.load_state_dict(state["online"])
        self.target.load_state_dict(state["target"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.env_steps = int(state["env_steps"])
        self.updates = int(state["updates"])
        self._train_rounds = int(state["train_rounds"])
        self.explore_generator.set_state(state["explore_generator"])
        self.sample_rng.bit_generator.state = state["sample_rng"]
