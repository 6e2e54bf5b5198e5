"""The off-policy actor-critic learner: a whole training run as one pure function.

    train = make_train(config)             # key -> (TrainState, metrics)
    state, metrics = jax.jit(train)(key)
    states, metrics = jax.jit(jax.vmap(train))(jax.random.split(key, 5))   # a seed sweep

A run is the thesis's loop (section 3.4.2, Algorithm 1): B parallel environments
collect `update_every` transitions into the replay buffer (with what the actors carry
between steps, e.g. MD-MADDPG's memory, and what they read), then one update round
trains every agent's critic and actor on a minibatch, then any auxiliary model of the
algorithm, and moves the targets by `tau`; every `eval_every` transitions the greedy
policy plays `eval_episodes` episodes. `updates_per_round` K > 1 chunks the loop at the
same update-to-data ratio: K x `update_every` transitions, then K update rounds back to
back (how torch learners such as BenchMARL spread their per-iteration overhead); K = 1
traces exactly the thesis's loop. The losses are the algorithm's objective
(`marljax.objectives`). Collection, replay, updates and evaluation are one XLA program.

The pieces are module-level pure functions of a `Learner` (what a config builds: the
environment, the networks, the action head, the buffer) and the `TrainState`:
`collect`, `update_critic`, `update_actor`, `update_auxiliary`, `update_targets`,
`update`, `advance`, `init`, and `evaluate`, which runs trained actor parameters in any
environment with the observations they were trained on (another number of agents where
the algorithm's parameters allow it). `make_trainer` binds them to one config as a
`Trainer`; the CLI calls `advance(state, periods)` chunk by chunk for its progress bar and
checkpoints, and the final state is the same either way (tested).

Decisions where the thesis is silent:
- One minibatch per round serves every agent (Algorithm 1 samples one per agent;
  openai/maddpg draws one index set for all agents, as here).
- Each agent's critic is updated first, then its actor against the updated critic,
  then the auxiliary models, then the targets (openai/maddpg's order).
- The TD target bootstraps through a time limit and not through a terminal state:
  the buffer stores the true next observation (`info["final_obs"]`) and
  `terminated`, not `done`.
- The policy loss adds `actor_reg` times the mean squared actor output (openai/maddpg's
  1e-3), which keeps Gumbel logits from drifting.
- Per-agent masks (environments that report them, `envs.core.environment`): the masks of
  each observation are stored with the transition and given to the networks and the
  losses, which leave inactive agents out. An environment without masks stores none, and
  its computation is exactly the one without them.
- Sequence replay (an algorithm's `sequence_length` is an integer L, not None): the
  buffer keeps each environment's transitions in time order (flashbax's trajectory
  buffer) with the carry each step started from; a sample is L consecutive steps, and the
  actors' carry is recomputed with the parameters being trained (or the targets) from the
  first step's stored carry over the first L - 1 steps (the burn-in, restarted where an
  episode starts). As in R2D2 (Kapturowski et al. 2019), the burn-in only produces the
  start state: no gradient flows back through it, so the loss differentiates the last
  step alone (its outputs, through the carry's effect on them, still reach every
  parameter of the recurrent network), at the backward pass of one step instead of L.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from typing import Any

import flashbax as fbx
import jax
import jax.numpy as jnp
import optax
import psutil
from flax import struct

import envs
from envs.core.wrappers import unwrapped
from marljax import algorithms, objectives
from marljax.actions import ActionHead
from marljax.config import Derived, TrainConfig, check_types, derive


@struct.dataclass
class HyperParams:
    """The traced hyper-parameters: vmap over them to sweep (e.g. learning rates)."""

    lr_actor: float
    lr_critic: float
    gamma: float
    tau: float
    actor_reg: float
    entropy_coef: float

    @classmethod
    def from_config(cls, config: TrainConfig) -> HyperParams:
        return cls(config.lr_actor, config.lr_critic, config.gamma, config.tau, config.actor_reg, config.maac.entropy_coef)


@struct.dataclass
class Transition:
    obs: jax.Array  # [N, obs_dim]
    action: jax.Array  # [N, A]: one-hot (discrete) or force (continuous) as executed
    reward: jax.Array  # [N]
    next_obs: jax.Array  # [N, obs_dim]: before any reset
    terminated: jax.Array  # []: no bootstrapping through it
    context: Any = ()  # what the actors saw besides obs (MD-MADDPG: the memory each agent read)
    next_carry: Any = ()  # what the actors keep after the step (MD-MADDPG: the memory)
    masks: Any = dataclasses.field(default_factory=dict)  # the masks of obs ({} where the environment has none)
    next_masks: Any = dataclasses.field(default_factory=dict)  # the masks of next_obs
    carry: Any = ()  # sequence replay only: the carry the step started from
    first: Any = ()  # sequence replay only: []: the step starts an episode


@struct.dataclass
class TrainState:
    actor: Any
    critic: Any
    target_actor: Any
    target_critic: Any
    actor_opt: Any
    critic_opt: Any
    buffer: Any
    env_state: Any
    obs: jax.Array  # [B, N, obs_dim]
    carry: Any  # [B, ...]: what the actors keep between steps (MD-MADDPG: the memory), reset per episode
    noise: jax.Array  # [B, N, A]: Ornstein-Uhlenbeck state (zeros when unused)
    episode_return: jax.Array  # [B]: running return (agents' mean reward) of each environment
    key: jax.Array
    hparams: HyperParams
    steps: jax.Array  # transitions collected
    episodes: jax.Array  # episodes finished
    updates: jax.Array  # update rounds done
    masks: Any = dataclasses.field(default_factory=dict)  # [B, ...]: the masks of obs
    auxiliary_opt: Any = dataclasses.field(default_factory=dict)  # name -> an auxiliary model's optimiser state
    best_actor: Any = None  # the actor parameters at the end of the period of the highest train_return
    best_return: Any = None  # []: that train_return; -inf until a period finishes an exploration episode


@dataclasses.dataclass(frozen=True)
class Learner:
    """What a config builds, which every piece of the run reads."""

    config: TrainConfig
    derived: Derived
    algorithm: algorithms.Algorithm
    env: Any
    venv: envs.VecEnv
    networks: algorithms.ActorCritic
    head: ActionHead
    buffer: Any  # the flashbax buffer's functions
    sequence_length: int | None  # None: single transitions; L: sequences of L steps

    buffer_bytes: int = 0  # of the seeds' replay buffers (`make_learner` measures them)

    @property
    def replays_sequences(self) -> bool:
        return self.sequence_length is not None


def validate(config: TrainConfig) -> tuple[Any, algorithms.Algorithm, Derived]:
    """Every check that can fail before compilation: (environment, algorithm, sizes)."""
    if not isinstance(config, TrainConfig):
        raise ValueError(f"expected a TrainConfig, got {type(config).__name__}")
    check_types(config)  # numbers are finite real numbers, tuples of integers, ...
    algorithm = algorithms.get(config.algo)
    env = config.make_env()  # unknown names and bad environment values fail here
    kind = "continuous" if env.continuous else "discrete"
    if kind not in algorithm.action_kinds:
        raise ValueError(f"{config.algo} supports {' and '.join(algorithm.action_kinds)} actions only; {config.env} is {kind}")
    for name in ("lr_actor", "lr_critic", "tau", "gumbel_temperature"):
        value = getattr(config, name)
        if not value > 0:
            raise ValueError(f"{name} must be > 0, got {value}")
    for name, low, high in (("gamma", 0.0, 1.0), ("tau", 0.0, 1.0)):
        value = getattr(config, name)
        if not low <= value <= high:
            raise ValueError(f"{name} must be in [{low}, {high}], got {value}")
    for name in ("grad_clip", "actor_reg", "ou_theta", "ou_sigma", "gaussian_sigma"):
        value = getattr(config, name)
        if not value >= 0:
            raise ValueError(f"{name} must be >= 0, got {value}")
    for name in ("actor_hidden", "critic_hidden"):
        sizes = getattr(config, name)
        if not sizes or any(not isinstance(s, int) or s < 1 for s in sizes):
            raise ValueError(f"{name} must be a non-empty tuple of positive layer sizes, got {sizes!r}")
    settings = config.settings()
    if not isinstance(settings, algorithm.settings):
        raise ValueError(f"{config.algo}'s settings must be a {algorithm.settings.__name__}, got {type(settings).__name__}")
    if hasattr(settings, "validate"):
        settings.validate(config)  # only the running algorithm's settings
    return env, algorithm, derive(config)


HOST = "this machine's RAM"


def available_memory(n_seeds: int) -> tuple[int, str]:
    """Bytes free for the seeds' buffers, and where: the accelerators' memory (over the devices
    the seeds are sharded on), or the host's available RAM on a CPU (`HOST`)."""
    devices = jax.devices()[: math.gcd(n_seeds, len(jax.devices()))]
    stats = [device.memory_stats() for device in devices] if devices[0].platform != "cpu" else []
    if stats and all(s and "bytes_limit" in s for s in stats):
        free = sum(s["bytes_limit"] - s.get("bytes_in_use", 0) for s in stats)
        return free, f"{len(devices)} {devices[0].device_kind} device(s)"
    return host_memory(), HOST


def host_memory() -> int:
    return psutil.virtual_memory().available


def buffer_bytes(config: TrainConfig, example: Any) -> int:
    """The bytes of the seeds' replay buffers: buffer_size transitions shaped like `example`, per seed."""
    return config.buffer_size * sum(math.prod(x.shape) * x.dtype.itemsize for x in jax.tree.leaves(example)) * config.seeds


# A checkpointed run on a CPU holds about this many times its buffers at its peak: the
# buffers, orbax's copies of the arrays it is writing (random floats do not compress), and
# what the allocator keeps of them after the write. Measured on the project's AMD EPYC
# (2026-12-24): TarMAC on Formation Control N = 4 at the thesis budget, 2 seeds, 3.76 GiB
# of buffers, 6.9 to 13.5 GiB resident over the periods after the buffers were full (most
# of the time 8.4 to 11.1) and 13.7 GiB at its peak, 3.6 times the buffers (the runtime's
# own gigabyte or so included); the 3-seed run beside a 5 GB process was killed at 17.8 GB.
CPU_CHECKPOINT_FOOTPRINT = 3.6


def check_memory(config: TrainConfig, needed: int, checkpointed: bool = False) -> None:
    """Refuses a config whose replay buffers (`needed` bytes) do not fit in the memory
    available now. The jitted program updates the buffers in place (XLA aliases the donated
    state: its memory analysis of one TarMAC period gives 0.04 GiB of temporaries beside
    0.38 GiB of buffers), so a run without checkpoints needs room for them once. A checkpointed run (`marljax.run`) on an accelerator copies
    the whole state into host RAM after each period and trains on while orbax writes it, so
    the host must hold the buffers too; on a CPU the writes need room as well
    (`CPU_CHECKPOINT_FOOTPRINT` times the buffers in all)."""
    what = (
        f"the replay buffers need {needed / 2**30:,.1f} GiB (buffer_size {config.buffer_size:,} x"
        f" {needed // (config.buffer_size * config.seeds):,} bytes per transition x {config.seeds} seed(s))"
    )
    advice = "lower buffer_size or seeds"
    available, where = available_memory(config.seeds)
    if needed > available:
        raise ValueError(f"{what}, but {where} has {available / 2**30:,.1f} GiB available; {advice}")
    if checkpointed and where == HOST and CPU_CHECKPOINT_FOOTPRINT * needed > available:
        raise ValueError(
            f"{what}, and a run that writes checkpoints on a CPU about {CPU_CHECKPOINT_FOOTPRINT} times that"
            f" ({CPU_CHECKPOINT_FOOTPRINT * needed / 2**30:,.1f} GiB: the buffers and orbax's copies while it"
            f" writes), but {where} has {available / 2**30:,.1f} GiB available; {advice}"
        )
    if checkpointed and where != HOST and needed > host_memory():
        raise ValueError(
            f"{what} on {where}, and the checkpoint's copy of them as much of {HOST}, which has"
            f" {host_memory() / 2**30:,.1f} GiB available; {advice}"
        )


def _optimizer(learning_rate: jax.Array, clip: float) -> optax.GradientTransformation:
    return optax.chain(optax.clip_by_global_norm(clip), optax.adam(learning_rate))


def _optimize(config, grads, opt_state, params, learning_rate, per_agent):
    """One Adam step; parameters with a leading agent axis get one optimiser (and gradient
    clip) per agent."""
    optimizer = _optimizer(learning_rate, config.grad_clip)
    update = jax.vmap(optimizer.update) if per_agent else optimizer.update
    updates, opt_state = update(grads, opt_state, params)
    return optax.apply_updates(params, updates), opt_state


def _opt_init(config, params, per_agent):
    optimizer = _optimizer(0.0, config.grad_clip)  # the state does not depend on the rate
    return jax.vmap(optimizer.init)(params) if per_agent else optimizer.init(params)


def _polyak(target: Any, online: Any, tau: jax.Array) -> Any:
    return jax.tree.map(lambda t, o: (1.0 - tau) * t + tau * o, target, online)


def _where_done(done: jax.Array, fresh: Any, carry: Any) -> Any:
    """The carry of each environment, back to `fresh` where its episode ended."""
    return jax.tree.map(lambda f, c: jnp.where(done.reshape(done.shape + (1,) * (c.ndim - 1)), f, c), fresh, carry)


# --- masks and carries ------------------------------------------------------------------------
def env_masks(venv: envs.VecEnv, env_state: Any) -> dict:
    """The masks of the current observations `[B, ...]`; `{}` for an environment without."""
    return venv.masks_of(env_state) if venv.env.masks else {}


def next_masks(venv: envs.VecEnv, info: dict) -> dict:
    """The masks of the step's last observations (`final_obs`), from its `info`."""
    return {name: info[name] for name in venv.env.masks}


def batched_carry(networks: algorithms.ActorCritic, n_agents: int, n_envs: int, masks: dict) -> Any:
    """The carry at an episode's start of each of `n_envs` environments (`masks` `[B, ...]`)."""
    if masks:
        return jax.vmap(lambda m: networks.init_carry(n_agents, m))(masks)
    return jax.tree.map(lambda x: jnp.broadcast_to(x, (n_envs,) + x.shape), networks.init_carry(n_agents, {}))


# --- collection ---------------------------------------------------------------------------
def collect(learner: Learner, state: TrainState, n_steps: int) -> tuple[TrainState, dict]:
    """`n_steps` steps of the B environments with exploration, every transition into the buffer."""
    config, venv, networks, head = learner.config, learner.venv, learner.networks, learner.head
    n = learner.env.n_agents
    act = jax.vmap(networks.step, in_axes=(None, 0, 0, 0))  # the B environments at once
    sequences = learner.replays_sequences

    def step(state, _):
        key, key_act, key_env = jax.random.split(state.key, 3)
        out, context, carry = act(state.actor, state.obs, state.carry, state.masks)
        action, noise = head.explore(key_act, out, state.noise)
        obs, env_state, reward, done, info = venv.step(key_env, state.env_state, head.to_env(action))
        transition = Transition(
            obs=state.obs,
            action=action,
            reward=reward,
            next_obs=info["final_obs"],
            terminated=info["terminated"],
            context=() if sequences else context,
            next_carry=() if sequences else carry,
            masks=state.masks,
            next_masks=next_masks(venv, info),
            carry=state.carry if sequences else (),
            first=(state.env_state.time == 0) if sequences else (),
        )
        masks = env_masks(venv, env_state)
        episode_return = state.episode_return + jnp.mean(reward, axis=-1)
        state = state.replace(
            buffer=learner.buffer.add(state.buffer, jax.tree.map(lambda x: x[:, None], transition) if sequences else transition),
            env_state=env_state,
            obs=obs,
            carry=_where_done(done, batched_carry(networks, n, config.n_envs, masks), carry),
            masks=masks,
            noise=jnp.where(done[:, None, None], 0.0, noise),
            episode_return=jnp.where(done, 0.0, episode_return),
            key=key,
            steps=state.steps + config.n_envs,
            episodes=state.episodes + jnp.sum(done),
        )
        return state, jnp.sum(jnp.where(done, episode_return, 0.0))

    episodes = state.episodes
    state, returns = jax.lax.scan(step, state, None, n_steps)
    return state, {"episodes": state.episodes - episodes, "return_sum": jnp.sum(returns)}


# --- replay -------------------------------------------------------------------------------------
def replay(learner: Learner, sample: Transition) -> objectives.Replay:
    """A sampled minibatch as the losses see it (`objectives.Replay`)."""
    networks = learner.networks
    act = jax.vmap(networks.step, in_axes=(None, 0, 0, 0))
    if not learner.replays_sequences:
        return objectives.Replay(
            batch=sample,
            outputs=lambda params: networks.policy(params, sample.obs, sample.context, sample.masks),
            next_outputs=lambda params: act(params, sample.next_obs, sample.next_carry, sample.next_masks)[0],
            masks=sample.masks,
            next_masks=sample.next_masks,
        )
    n = learner.env.n_agents
    last = jax.tree.map(lambda x: x[:, -1], sample)

    def run(params):
        """(outputs at the last step `[B, N, A]`, the carry it left) from each window's first
        stored carry, with `params`: the burn-in, then the trained step."""

        def one(window):  # leaves [L, ...]
            def body(carry, t):
                fresh = networks.init_carry(n, t.masks)
                carry = jax.tree.map(lambda f, c: jnp.where(t.first, f, c), fresh, carry)  # an episode starts
                out, _, carry = networks.step(params, t.obs, carry, t.masks)
                return carry, out

            burn_in = jax.tree.map(lambda x: x[:-1], window)
            start, _ = jax.lax.scan(body, jax.tree.map(lambda x: x[0], window.carry), burn_in)
            # The burn-in only sets the start state (R2D2): no backward pass through it.
            carry, out = body(jax.lax.stop_gradient(start), jax.tree.map(lambda x: x[-1], window))
            return out, carry

        return jax.vmap(one)(sample)

    return objectives.Replay(
        batch=last,
        outputs=lambda params: run(params)[0],
        next_outputs=lambda params: act(params, last.next_obs, run(params)[1], last.next_masks)[0],
        masks=last.masks,
        next_masks=last.next_masks,
    )


# --- one update round -----------------------------------------------------------------------
def update_critic(learner: Learner, state: TrainState, batch: objectives.Replay, key: jax.Array) -> tuple[TrainState, dict]:
    """One step of every critic towards its TD target, from the target networks."""
    networks, objective = learner.networks, learner.algorithm.objective
    target = objective.critic_target(networks, learner.head, batch, state.target_actor, state.target_critic, key, state.hparams)

    def loss(params):
        per_agent, q = objectives.critic_loss(networks, batch, params, target)
        return jnp.sum(per_agent), (per_agent, jnp.mean(q))

    (_, (critic_losses, q_mean)), grads = jax.value_and_grad(loss, has_aux=True)(state.critic)
    critic, critic_opt = _optimize(
        learner.config, grads, state.critic_opt, state.critic, state.hparams.lr_critic, networks.critic_per_agent
    )
    return state.replace(critic=critic, critic_opt=critic_opt), {"critic_loss": jnp.mean(critic_losses), "q": q_mean}


def update_actor(learner: Learner, state: TrainState, batch: objectives.Replay, key: jax.Array) -> tuple[TrainState, dict]:
    """One step of every actor through the state's critics (of the actors' own parameters:
    the auxiliary models inside them train on their own losses only)."""
    networks, objective = learner.networks, learner.algorithm.objective
    own, models = objectives.split_models(networks.auxiliary, state.actor)

    def loss(params):
        actor = objectives.join_models(params, models)
        per_agent = objective.actor_loss(networks, learner.head, batch, actor, state.critic, key, state.hparams)
        return jnp.sum(per_agent), per_agent

    (_, actor_losses), grads = jax.value_and_grad(loss, has_aux=True)(own)
    own, actor_opt = _optimize(learner.config, grads, state.actor_opt, own, state.hparams.lr_actor, networks.actor_per_agent)
    actor = objectives.join_models(own, models)
    return state.replace(actor=actor, actor_opt=actor_opt), {"actor_loss": jnp.mean(actor_losses)}


def update_auxiliary(learner: Learner, state: TrainState, batch: objectives.Replay, key: jax.Array) -> tuple[TrainState, dict]:
    """One step of each auxiliary model (`actor_params[name]`) on its own loss, with its own
    optimiser, against the actors as the actor step left them."""
    actor, opt_states, metrics = state.actor, dict(state.auxiliary_opt), {}
    for index, model in enumerate(learner.networks.auxiliary):

        def loss(params, model=model, actor=actor, index=index):
            return model.loss({**actor, model.name: params}, batch, jax.random.fold_in(key, index))

        (_, model_metrics), grads = jax.value_and_grad(loss, has_aux=True)(actor[model.name])
        params, opt_states[model.name] = _optimize(
            learner.config, grads, opt_states[model.name], actor[model.name], model.learning_rate, model.per_agent
        )
        actor = {**actor, model.name: params}
        metrics.update({f"{model.name}_{name}": value for name, value in model_metrics.items()})
    return state.replace(actor=actor, auxiliary_opt=opt_states), metrics


def update_targets(state: TrainState) -> TrainState:
    tau = state.hparams.tau
    return state.replace(
        target_actor=_polyak(state.target_actor, state.actor, tau),
        target_critic=_polyak(state.target_critic, state.critic, tau),
    )


def update(learner: Learner, state: TrainState) -> tuple[TrainState, dict]:
    key, key_sample, key_target, key_policy = jax.random.split(state.key, 4)
    batch = replay(learner, learner.buffer.sample(state.buffer, key_sample).experience)
    state, critic_metrics = update_critic(learner, state, batch, key_target)  # critics first
    state, actor_metrics = update_actor(learner, state, batch, key_policy)  # then actors, through the updated critics
    # The models' keys are folded from the policy's, so that a run without them draws as before.
    state, auxiliary_metrics = update_auxiliary(learner, state, batch, jax.random.fold_in(key_policy, 1))
    state = update_targets(state)
    return state.replace(key=key, updates=state.updates + 1), {**critic_metrics, **actor_metrics, **auxiliary_metrics}


def iteration(learner: Learner, state: TrainState, _) -> tuple[TrainState, dict]:
    """One collection, then its `updates_per_round` update rounds."""
    state, collected = collect(learner, state, learner.derived.steps_per_collection)
    if learner.config.updates_per_round == 1:  # the thesis's schedule, traced as it was before chunking
        state, metrics = update(learner, state)
    else:
        state, metrics = jax.lax.scan(lambda state, _: update(learner, state), state, None, learner.config.updates_per_round)
    return state, {**collected, **metrics}


# --- evaluation -----------------------------------------------------------------------------
def greedy_policy(learner: Learner, actor_params: Any, message_noise: float = 0.0, env: Any = None) -> envs.RecurrentPolicy:
    """The learned deterministic policy, executed decentralised (section 3.2.3), in
    `envs.evaluate`'s layout, in the learner's environment or `env` (see `evaluate`);
    `message_noise` corrupts the agents' messages (section 3.6.2)."""
    if message_noise and not learner.algorithm.corruptible:
        raise ValueError(f"message_noise needs an algorithm whose agents exchange messages; {learner.config.algo} does not")
    if not message_noise >= 0:
        raise ValueError(f"message_noise must be >= 0, got {message_noise}")
    env = learner.env if env is None else check_evaluation_env(learner, env)
    networks, head = learner.networks, learner.head

    def agent_step(params, obs, carry, masks, key):
        return networks.execution_step(params, obs, carry, masks, key, message_noise)

    def init(n_envs):
        masks = {name: jnp.ones(shape.shape, shape.dtype) for name, shape in _mask_shapes(env, n_envs).items()}
        return batched_carry(networks, env.n_agents, n_envs, masks)

    def step(key, obs, env_state, carry):
        keys = jax.random.split(key, obs.shape[0])
        masks = env_masks(envs.VecEnv(env, obs.shape[0]), env_state)
        out, _, carry = jax.vmap(agent_step, in_axes=(None, 0, 0, 0, 0))(actor_params, obs, carry, masks, keys)
        return head.to_env(head.greedy(out)), carry

    return envs.RecurrentPolicy(init=init, step=step)


def _mask_shapes(env: Any, n_envs: int) -> dict:
    if not env.masks:
        return {}
    venv = envs.VecEnv(env, n_envs)
    return jax.eval_shape(lambda key: venv.masks_of(venv.reset(key)[1]), jax.random.key(0))


def check_evaluation_env(learner: Learner, env: Any) -> Any:
    """`env` if the learner's actors can run in it: the same observation and action layout,
    and the same number of agents unless the algorithm's actor parameters are independent of it."""
    env = unwrapped(env)
    trained = learner.env
    if (env.obs_dim, env.action_size, env.continuous) != (trained.obs_dim, trained.action_size, trained.continuous):
        raise ValueError(
            f"{learner.config.algo} was trained on {trained.name} (observations of {trained.obs_dim}, actions of"
            f" {trained.action_size}{', continuous' if trained.continuous else ''}); {env.name} has observations of"
            f" {env.obs_dim} and actions of {env.action_size}{', continuous' if env.continuous else ''}"
        )
    free = learner.algorithm.agent_count_free(learner.config, learner.config.settings())
    if env.n_agents != trained.n_agents and not free:
        raise ValueError(
            f"{learner.config.algo}'s trained parameters hold {trained.n_agents} agents with these settings, so they cannot"
            f" run {env.n_agents}; algorithms whose parameters are independent of the number of agents can"
            " (marljax list)"
        )
    return env


def evaluate(
    learner: Learner, actor_params: Any, key: jax.Array, n_episodes: int, message_noise: float = 0.0, env: Any = None
) -> dict:
    """Per-episode metrics of the greedy policy over `n_episodes` episodes, in the learner's
    environment or in `env` (other params, or another number of agents for parameters
    independent of it)."""
    env = learner.env if env is None else check_evaluation_env(learner, env)
    return envs.episode_metrics(env, greedy_policy(learner, actor_params, message_noise, env), n_episodes)(key)


def keep_best(state: TrainState, train_return: jax.Array, measured: jax.Array) -> TrainState:
    """The best model by training reward (thesis section 4.4.1: "the best model (chosen according
    to the best average reward returned during training)"): the actors of a period whose
    exploration episodes' mean return beats every earlier period's replace the kept ones; a
    period that finished no episode (`measured` False) has no return to compare. A select, not
    a branch, so that each seed of a vmapped sweep keeps its own; ties keep the earlier period."""
    better = measured & (train_return > state.best_return)
    best_actor = jax.tree.map(lambda new, old: jnp.where(better, new, old), state.actor, state.best_actor)
    return state.replace(best_actor=best_actor, best_return=jnp.where(better, train_return, state.best_return))


def period(learner: Learner, state: TrainState, _) -> tuple[TrainState, dict]:
    config = learner.config
    state, rounds = jax.lax.scan(functools.partial(iteration, learner), state, None, learner.derived.collections_per_period)
    key, key_eval = jax.random.split(state.key)
    evaluation = evaluate(learner, state.actor, key_eval, config.eval_episodes)
    finite = jnp.all(jnp.array([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves((state.actor, state.critic))]))
    finished = jnp.sum(rounds["episodes"])
    train_return = jnp.sum(rounds["return_sum"]) / jnp.maximum(finished, 1)
    state = keep_best(state, train_return, finished > 0)
    metrics = {
        "steps": state.steps,
        "episodes": state.episodes,  # finished since the start, warm-up included
        "train_return": train_return,
        "critic_loss": jnp.mean(rounds["critic_loss"]),
        "actor_loss": jnp.mean(rounds["actor_loss"]),
        "q": jnp.mean(rounds["q"]),
        "eval_return": jnp.mean(evaluation["return"]),
        "finite": finite & jnp.all(jnp.isfinite(rounds["critic_loss"])) & jnp.all(jnp.isfinite(rounds["actor_loss"])),
    }
    return state.replace(key=key), metrics


def advance(learner: Learner, state: TrainState, n_periods: int) -> tuple[TrainState, dict]:
    """`n_periods` evaluation periods (static): metrics stacked over them."""
    return jax.lax.scan(functools.partial(period, learner), state, None, n_periods)


# --- the start ----------------------------------------------------------------------------------
def example_transition(learner: Learner, actor: Any, obs: jax.Array, masks: dict) -> Transition:
    """What the buffer stores per transition, from one environment's observation and masks."""
    networks, n = learner.networks, obs.shape[-2]
    carry = networks.init_carry(n, masks)
    _, context, _ = networks.step(actor, obs, carry, masks)
    sequences = learner.replays_sequences
    return Transition(
        obs=obs,
        action=jnp.zeros((n, learner.env.action_size)),
        reward=jnp.zeros((n,)),
        next_obs=obs,
        terminated=jnp.zeros((), bool),
        context=() if sequences else context,
        next_carry=() if sequences else carry,
        masks=masks,
        next_masks=masks,
        carry=carry if sequences else (),
        first=jnp.zeros((), bool) if sequences else (),
    )


def init(learner: Learner, key: jax.Array, hparams: HyperParams | None = None) -> TrainState:
    """Networks, optimisers and environments from `key`, then the warm-up collection."""
    config, networks = learner.config, learner.networks
    hparams = HyperParams.from_config(config) if hparams is None else hparams
    key, key_net, key_env = jax.random.split(key, 3)
    obs, env_state = learner.venv.reset(key_env)
    actor, critic = networks.init(key_net, obs[0])
    masks = env_masks(learner.venv, env_state)
    own, models = objectives.split_models(networks.auxiliary, actor)
    example = example_transition(learner, actor, obs[0], jax.tree.map(lambda x: x[0], masks))
    state = TrainState(
        actor=actor,
        critic=critic,
        target_actor=actor,
        target_critic=critic,
        actor_opt=_opt_init(config, own, networks.actor_per_agent),
        critic_opt=_opt_init(config, critic, networks.critic_per_agent),
        buffer=learner.buffer.init(example),
        env_state=env_state,
        obs=obs,
        carry=batched_carry(networks, learner.env.n_agents, config.n_envs, masks),
        noise=jnp.zeros((config.n_envs, learner.env.n_agents, learner.env.action_size)),
        episode_return=jnp.zeros((config.n_envs,)),
        key=key,
        hparams=hparams,
        steps=jnp.zeros((), jnp.int32),
        episodes=jnp.zeros((), jnp.int32),
        updates=jnp.zeros((), jnp.int32),
        masks=masks,
        auxiliary_opt={model.name: _opt_init(config, models[model.name], model.per_agent) for model in networks.auxiliary},
        best_actor=actor,
        best_return=jnp.full((), -jnp.inf),
    )
    state, _ = collect(learner, state, learner.derived.warmup_steps)
    return state


def make_buffer(config: TrainConfig, sequence_length: int | None) -> Any:
    """flashbax's item buffer for single transitions (`sequence_length` None); its trajectory
    buffer, one time axis per environment, for sequences."""
    if sequence_length is None:
        return fbx.make_item_buffer(
            max_length=config.buffer_size, min_length=config.batch_size, sample_batch_size=config.batch_size, add_batches=True
        )
    return fbx.make_trajectory_buffer(
        add_batch_size=config.n_envs,
        sample_batch_size=config.batch_size,
        sample_sequence_length=sequence_length,
        period=1,
        min_length_time_axis=sequence_length,
        max_length_time_axis=config.buffer_size // config.n_envs,  # buffer_size transitions in all
    )


def make_learner(config: TrainConfig) -> Learner:
    """Checks `config` (before anything compiles) and builds what its run reads."""
    env, algorithm, derived = validate(config)
    settings = config.settings()
    sequence_length = algorithm.sequence_length(settings)
    room = min(config.buffer_size // config.n_envs, derived.warmup_steps)
    if sequence_length is not None and sequence_length > room:
        raise ValueError(
            f"{config.algo} replays sequences of {sequence_length} steps of each environment (ST-MARL: burn_in + 1):"
            f" they must fit in the buffer (buffer_size / n_envs = {config.buffer_size // config.n_envs} steps) and in"
            f" the warm-up (learning_starts / n_envs = {derived.warmup_steps} steps); lower burn_in or raise those"
        )
    venv = envs.VecEnv(env, config.n_envs)
    networks = algorithm.build(env.obs_dim, env.action_size, config, settings)
    learner = Learner(
        config=config,
        derived=derived,
        algorithm=algorithm,
        env=env,
        venv=venv,
        networks=networks,
        head=ActionHead.from_config(config, env.action_size, env.continuous),
        buffer=make_buffer(config, sequence_length),
        sequence_length=sequence_length,
    )

    def example(key):
        obs, env_state = envs.VecEnv(env, 1).reset(key)
        masks = jax.tree.map(lambda x: x[0], env_masks(envs.VecEnv(env, 1), env_state))
        return example_transition(learner, networks.init(key, obs[0])[0], obs[0], masks)

    needed = buffer_bytes(config, jax.eval_shape(example, jax.random.key(0)))  # traced only: nothing compiles
    check_memory(config, needed)
    return dataclasses.replace(learner, buffer_bytes=needed)


@dataclasses.dataclass(frozen=True)
class Trainer:
    """A config's learner with its pure functions bound (the optax / flashbax shape)."""

    learner: Learner
    init: Callable[[jax.Array, HyperParams | None], TrainState]
    advance: Callable[[TrainState, int], tuple[TrainState, dict]]
    collect: Callable[[TrainState, int], tuple[TrainState, dict]]
    update: Callable[[TrainState], tuple[TrainState, dict]]
    replay: Callable[[Transition], objectives.Replay]
    """A minibatch drawn from the buffer (`buffer.sample(...).experience`) as the losses see it."""
    update_critic: Callable[[TrainState, objectives.Replay, jax.Array], tuple[TrainState, dict]]
    update_actor: Callable[[TrainState, objectives.Replay, jax.Array], tuple[TrainState, dict]]
    update_auxiliary: Callable[[TrainState, objectives.Replay, jax.Array], tuple[TrainState, dict]]
    update_targets: Callable[[TrainState], TrainState]
    evaluate: Callable[..., dict]
    """`(actor_params, key, n_episodes, message_noise=0.0, env=None) -> {metric: [n_episodes]}`."""
    greedy_policy: Callable[..., envs.RecurrentPolicy]
    """`(actor_params, message_noise=0.0, env=None) -> envs.RecurrentPolicy`."""

    def __getattr__(self, name: str) -> Any:
        """The learner's parts as the trainer's own: `trainer.config`, `.env`, `.networks`, ..."""
        if name == "learner":  # missing only while a copy is being built
            raise AttributeError(name)
        return getattr(self.learner, name)

    def init_actor(self, key: jax.Array) -> Any:
        """Actor parameters as `init` makes them (their shapes, for loading trained ones)."""
        obs, _ = self.venv.reset(key)
        return self.networks.init(key, obs[0])[0]

    def train(self, key: jax.Array, hparams: HyperParams | None = None) -> tuple[TrainState, dict]:
        """The whole run: init, then every evaluation period."""
        return self.advance(self.init(key, hparams), self.derived.n_periods)


def make_trainer(config: TrainConfig) -> Trainer:
    learner = make_learner(config)
    bind = functools.partial
    return Trainer(
        learner=learner,
        init=bind(init, learner),
        advance=bind(advance, learner),
        collect=bind(collect, learner),
        update=bind(update, learner),
        replay=bind(replay, learner),
        update_critic=bind(update_critic, learner),
        update_actor=bind(update_actor, learner),
        update_auxiliary=bind(update_auxiliary, learner),
        update_targets=update_targets,
        evaluate=bind(evaluate, learner),
        greedy_policy=bind(greedy_policy, learner),
    )


def make_train(config: TrainConfig) -> Callable[..., tuple[TrainState, dict]]:
    """`train(key, hparams=None) -> (final TrainState, metrics per evaluation period)`, pure."""
    return make_trainer(config).train
