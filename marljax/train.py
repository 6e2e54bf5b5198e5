"""The off-policy actor-critic learner: a whole training run as one pure function.

    train = make_train(config)             # key -> (TrainState, metrics)
    state, metrics = jax.jit(train)(key)
    states, metrics = jax.jit(jax.vmap(train))(jax.random.split(key, 5))   # a seed sweep

A run is the thesis's loop (section 3.4.2, Algorithm 1): B parallel environments
collect `update_every` transitions into the replay buffer (with what the actors carry
between steps, e.g. MD-MADDPG's memory, and what they read), then one update round
trains every agent's critic and actor on a minibatch and moves the targets by `tau`;
every `eval_every` transitions the greedy policy plays `eval_episodes` episodes.
`updates_per_round` K > 1 chunks the loop at the same update-to-data ratio: K x
`update_every` transitions, then K update rounds back to back (how torch learners such
as BenchMARL spread their per-iteration overhead); K = 1 traces exactly the thesis's loop. The
losses are the algorithm's objective: "deterministic" (the DDPG family, eq. 3.9-3.10)
or "soft" (MAAC's soft actor-critic). Collection, replay, updates and evaluation are
one XLA program. `make_trainer` exposes the pieces: `init` (reset and the warm-up
collection of `learning_starts` transitions), and `advance(state, periods)`, which the
CLI calls chunk by chunk for its progress bar and checkpoints; the final state is the
same either way (tested). `collect`, `update_critic`, `update_actor` and `update_targets`
are the parts of a round, for profiling.

Decisions where the thesis is silent:
- One minibatch per round serves every agent (Algorithm 1 samples one per agent;
  openai/maddpg draws one index set for all agents, as here).
- Each agent's critic is updated first, then its actor against the updated critic,
  then the targets (openai/maddpg's order).
- The TD target bootstraps through a time limit and not through a terminal state:
  the buffer stores the true next observation (`info["final_obs"]`) and
  `terminated`, not `done`.
- The policy loss adds `actor_reg` times the mean squared actor output (openai/maddpg's
  1e-3), which keeps Gumbel logits from drifting.
"""

from __future__ import annotations

import dataclasses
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
from envs.core.environment import is_integer
from marljax import algorithms, losses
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
        return cls(config.lr_actor, config.lr_critic, config.gamma, config.tau, config.actor_reg, config.entropy_coef)


@struct.dataclass
class Transition:
    obs: jax.Array  # [N, obs_dim]
    action: jax.Array  # [N, A]: one-hot (discrete) or force (continuous) as executed
    reward: jax.Array  # [N]
    next_obs: jax.Array  # [N, obs_dim]: before any reset
    terminated: jax.Array  # []: no bootstrapping through it
    context: Any = ()  # what the actors saw besides obs (MD-MADDPG: the memory each agent read)
    next_carry: Any = ()  # what the actors keep after the step (MD-MADDPG: the memory)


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


@dataclasses.dataclass(frozen=True)
class Trainer:
    """A config's learner as bound pure functions (the optax / flashbax shape)."""

    config: TrainConfig
    derived: Derived
    env: Any
    venv: envs.VecEnv
    networks: algorithms.ActorCritic
    head: ActionHead
    buffer: Any  # the flashbax buffer's functions
    init: Callable[[jax.Array, HyperParams | None], TrainState]
    advance: Callable[[TrainState, int], tuple[TrainState, dict]]
    collect: Callable[[TrainState, int], tuple[TrainState, dict]]
    update: Callable[[TrainState], tuple[TrainState, dict]]
    update_critic: Callable[[TrainState, Transition, jax.Array], tuple[TrainState, dict]]
    update_actor: Callable[[TrainState, Transition, jax.Array], tuple[TrainState, dict]]
    update_targets: Callable[[TrainState], TrainState]
    evaluate: Callable[[Any, jax.Array, int], dict]

    greedy_policy: Callable[..., envs.RecurrentPolicy]

    def train(self, key: jax.Array, hparams: HyperParams | None = None) -> tuple[TrainState, dict]:
        """The whole run: init, then every evaluation period."""
        return self.advance(self.init(key, hparams), self.derived.n_periods)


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
    for name in ("grad_clip", "actor_reg", "ou_theta", "ou_sigma", "gaussian_sigma", "entropy_coef"):
        value = getattr(config, name)
        if not value >= 0:
            raise ValueError(f"{name} must be >= 0, got {value}")
    for name in ("actor_hidden", "critic_hidden", "encoder_hidden", "action_hidden"):
        sizes = getattr(config, name)
        if not sizes or any(not isinstance(s, int) or s < 1 for s in sizes):
            raise ValueError(f"{name} must be a non-empty tuple of positive layer sizes, got {sizes!r}")
    for name in ("embedding_size", "context_size", "memory_size", "comm_steps", "attention_heads"):
        value = getattr(config, name)
        if not is_integer(value) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    if config.critic_hidden[-1] % config.attention_heads:
        raise ValueError(
            f"attention_heads ({config.attention_heads}) must divide the last critic layer ({config.critic_hidden[-1]})"
        )
    return env, algorithm, derive(config)


def available_memory(n_seeds: int) -> tuple[int, str]:
    """Bytes free for the seeds' buffers, and where: the accelerators' memory (over the devices
    the seeds are sharded on), or the host's available RAM on a CPU."""
    devices = jax.devices()[: math.gcd(n_seeds, len(jax.devices()))]
    stats = [device.memory_stats() for device in devices] if devices[0].platform != "cpu" else []
    if stats and all(s and "bytes_limit" in s for s in stats):
        free = sum(s["bytes_limit"] - s.get("bytes_in_use", 0) for s in stats)
        return free, f"{len(devices)} {devices[0].device_kind} device(s)"
    return psutil.virtual_memory().available, "this machine's RAM"


def check_memory(config: TrainConfig, example: Any) -> int:
    """The bytes the replay buffers need (buffer_size transitions shaped like `example`, per
    seed); refuses a config whose buffers do not fit in the memory available now."""
    per_transition = sum(math.prod(x.shape) * x.dtype.itemsize for x in jax.tree.leaves(example))
    needed = config.buffer_size * per_transition * config.seeds
    available, where = available_memory(config.seeds)
    if needed > available:
        raise ValueError(
            f"the replay buffers need {needed / 2**30:,.1f} GiB (buffer_size {config.buffer_size:,} x {per_transition:,}"
            f" bytes per transition x {config.seeds} seed(s)), but {where} has {available / 2**30:,.1f} GiB available;"
            " lower buffer_size or seeds"
        )
    return needed


def _optimizer(learning_rate: jax.Array, clip: float) -> optax.GradientTransformation:
    return optax.chain(optax.clip_by_global_norm(clip), optax.adam(learning_rate))


def _polyak(target: Any, online: Any, tau: jax.Array) -> Any:
    return jax.tree.map(lambda t, o: (1.0 - tau) * t + tau * o, target, online)


def _where_done(done: jax.Array, fresh: Any, carry: Any) -> Any:
    """The carry of each environment, back to `fresh` where its episode ended."""
    return jax.tree.map(lambda f, c: jnp.where(done.reshape(done.shape + (1,) * (c.ndim - 1)), f, c), fresh, carry)


def make_trainer(config: TrainConfig) -> Trainer:
    env, algorithm, derived = validate(config)
    venv = envs.VecEnv(env, config.n_envs)
    n, action_size = env.n_agents, env.action_size
    networks = algorithm.build(n, env.obs_dim, action_size, config)
    head = ActionHead.from_config(config, action_size, env.continuous)

    def example_transition(actor: Any, obs: jax.Array) -> Transition:
        """What the buffer stores per transition, from one environment's observation."""
        _, context, _ = networks.step(actor, obs, networks.init_carry())
        return Transition(
            obs=obs,
            action=jnp.zeros((n, action_size)),
            reward=jnp.zeros((n,)),
            next_obs=obs,
            terminated=jnp.zeros((), bool),
            context=context,
            next_carry=networks.init_carry(),
        )

    shapes = jax.eval_shape(lambda k: example_transition(networks.init(k)[0], jnp.zeros((n, env.obs_dim))), jax.random.key(0))
    check_memory(config, shapes)  # traced only: nothing compiles
    buffer = fbx.make_item_buffer(
        max_length=config.buffer_size, min_length=config.batch_size, sample_batch_size=config.batch_size, add_batches=True
    )

    # Parameters with a leading agent axis get one optimiser (and gradient clip) per agent.
    def optimize(grads, opt_state, params, learning_rate, per_agent):
        optimizer = _optimizer(learning_rate, config.grad_clip)
        update = jax.vmap(optimizer.update) if per_agent else optimizer.update
        updates, opt_state = update(grads, opt_state, params)
        return optax.apply_updates(params, updates), opt_state

    def opt_init(params, per_agent):
        optimizer = _optimizer(0.0, config.grad_clip)  # the state does not depend on the rate
        return jax.vmap(optimizer.init)(params) if per_agent else optimizer.init(params)

    # --- collection -----------------------------------------------------------------------
    act = jax.vmap(networks.step, in_axes=(None, 0, 0))  # the B environments at once

    def batched_carry(n_envs: int) -> Any:
        return jax.tree.map(lambda x: jnp.broadcast_to(x, (n_envs,) + x.shape), networks.init_carry())

    def collect(state: TrainState, n_steps: int) -> tuple[TrainState, dict]:
        def step(state, _):
            key, key_act, key_env = jax.random.split(state.key, 3)
            out, context, carry = act(state.actor, state.obs, state.carry)
            action, noise = head.explore(key_act, out, state.noise)
            obs, env_state, reward, done, info = venv.step(key_env, state.env_state, head.to_env(action))
            transition = Transition(state.obs, action, reward, info["final_obs"], info["terminated"], context, carry)
            episode_return = state.episode_return + jnp.mean(reward, axis=-1)
            state = state.replace(
                buffer=buffer.add(state.buffer, transition),
                env_state=env_state,
                obs=obs,
                carry=_where_done(done, batched_carry(config.n_envs), carry),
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

    # --- one update round -----------------------------------------------------------------
    def deterministic_targets(state, batch, key):
        """Eq. 3.10's y_i, the target actors acting in the next state from the carry the
        step left (MD-MADDPG: the memory after every agent's write)."""
        next_out, _, _ = act(state.target_actor, batch.next_obs, batch.next_carry)
        next_q = networks.q(state.target_critic, batch.next_obs, losses.same_joint_action(head.relaxed(key, next_out)))
        return losses.td_target(batch.reward, batch.terminated, next_q, state.hparams.gamma)

    def deterministic_actor_loss(params, critic, batch, key, hp):
        """Eq. 3.9: agent i's action from its policy (at the stored context), the others' from
        the buffer, through agent i's critic."""
        out = networks.policy(params, batch.obs, batch.context)
        joint = losses.own_action_replaced(batch.action, head.relaxed(key, out))
        return losses.actor_loss(networks.q(critic, batch.obs, joint), out, hp.actor_reg)

    def soft_targets(state, batch, key):
        """MAAC's y_i: the target policies' sampled next actions, minus alpha log pi'."""
        logits = networks.policy(state.target_actor, batch.next_obs, ())
        next_actions = losses.sample_one_hot(key, logits)
        next_q = networks.q(state.target_critic, batch.next_obs, losses.same_joint_action(next_actions))
        soft_q = next_q - state.hparams.entropy_coef * losses.log_prob(logits, next_actions)
        return losses.td_target(batch.reward, batch.terminated, soft_q, state.hparams.gamma)

    def soft_actor_loss(params, critic, batch, key, hp):
        """MAAC's policy gradient with the counterfactual baseline, every agent's action
        sampled from its current policy."""
        logits = networks.policy(params, batch.obs, ())
        actions = losses.sample_one_hot(key, logits)
        q_all = networks.q_all(critic, batch.obs, losses.same_joint_action(actions))
        return losses.soft_actor_loss(logits, actions, q_all, hp.entropy_coef, hp.actor_reg)

    if algorithm.objective == "soft":
        critic_targets, policy_loss = soft_targets, soft_actor_loss
    else:
        critic_targets, policy_loss = deterministic_targets, deterministic_actor_loss

    def update_critic(state: TrainState, batch: Transition, key: jax.Array) -> tuple[TrainState, dict]:
        """One step of every critic towards its TD target, from the target networks."""
        target = critic_targets(state, batch, key)

        def critic_loss(params):
            q = networks.q(params, batch.obs, losses.same_joint_action(batch.action))
            per_agent = losses.critic_loss(q, target)
            return jnp.sum(per_agent), (per_agent, jnp.mean(q))

        (_, (critic_losses, q_mean)), grads = jax.value_and_grad(critic_loss, has_aux=True)(state.critic)
        critic, critic_opt = optimize(grads, state.critic_opt, state.critic, state.hparams.lr_critic, networks.critic_per_agent)
        return state.replace(critic=critic, critic_opt=critic_opt), {"critic_loss": jnp.mean(critic_losses), "q": q_mean}

    def update_actor(state: TrainState, batch: Transition, key: jax.Array) -> tuple[TrainState, dict]:
        """One step of every actor through the state's critics."""

        def actor_loss(params):
            per_agent = policy_loss(params, state.critic, batch, key, state.hparams)
            return jnp.sum(per_agent), per_agent

        (_, actor_losses), grads = jax.value_and_grad(actor_loss, has_aux=True)(state.actor)
        actor, actor_opt = optimize(grads, state.actor_opt, state.actor, state.hparams.lr_actor, networks.actor_per_agent)
        return state.replace(actor=actor, actor_opt=actor_opt), {"actor_loss": jnp.mean(actor_losses)}

    def update_targets(state: TrainState) -> TrainState:
        tau = state.hparams.tau
        return state.replace(
            target_actor=_polyak(state.target_actor, state.actor, tau),
            target_critic=_polyak(state.target_critic, state.critic, tau),
        )

    def update(state: TrainState) -> tuple[TrainState, dict]:
        key, key_sample, key_target, key_policy = jax.random.split(state.key, 4)
        batch = buffer.sample(state.buffer, key_sample).experience
        state, critic_metrics = update_critic(state, batch, key_target)  # critics first
        state, actor_metrics = update_actor(state, batch, key_policy)  # then actors, through the updated critics
        state = update_targets(state)
        return state.replace(key=key, updates=state.updates + 1), {**critic_metrics, **actor_metrics}

    def iteration(state: TrainState, _) -> tuple[TrainState, dict]:
        """One collection, then its `updates_per_round` update rounds."""
        state, collected = collect(state, derived.steps_per_collection)
        if config.updates_per_round == 1:  # the thesis's schedule, traced as it was before chunking
            state, losses = update(state)
        else:
            state, losses = jax.lax.scan(lambda state, _: update(state), state, None, config.updates_per_round)
        return state, {**collected, **losses}

    # --- evaluation -------------------------------------------------------------------------
    def greedy_policy(actor_params: Any, message_noise: float = 0.0) -> envs.RecurrentPolicy:
        """The learned deterministic policy, executed decentralised (section 3.2.3), in
        `envs.evaluate`'s layout; `message_noise` corrupts the agents' messages (section 3.6.2)."""
        if message_noise and not algorithm.corruptible:
            raise ValueError(f"message_noise needs an algorithm whose agents exchange messages; {config.algo} does not")
        if not message_noise >= 0:
            raise ValueError(f"message_noise must be >= 0, got {message_noise}")

        def agent_step(params, obs, carry, key):
            return networks.step(params, obs, carry, key, message_noise)

        def step(key, obs, env_state, carry):
            keys = jax.random.split(key, obs.shape[0])
            out, _, carry = jax.vmap(agent_step, in_axes=(None, 0, 0, 0))(actor_params, obs, carry, keys)
            return head.to_env(head.greedy(out)), carry

        return envs.RecurrentPolicy(init=batched_carry, step=step)

    def evaluate(actor_params: Any, key: jax.Array, n_episodes: int, message_noise: float = 0.0) -> dict:
        """Per-episode metrics of the greedy policy over `n_episodes` episodes."""
        return envs.episode_metrics(env, greedy_policy(actor_params, message_noise), n_episodes)(key)

    def period(state: TrainState, _) -> tuple[TrainState, dict]:
        state, rounds = jax.lax.scan(iteration, state, None, derived.collections_per_period)
        key, key_eval = jax.random.split(state.key)
        evaluation = evaluate(state.actor, key_eval, config.eval_episodes)
        finite = jnp.all(jnp.array([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves((state.actor, state.critic))]))
        metrics = {
            "steps": state.steps,
            "episodes": state.episodes,  # finished since the start, warm-up included
            "train_return": jnp.sum(rounds["return_sum"]) / jnp.maximum(jnp.sum(rounds["episodes"]), 1),
            "critic_loss": jnp.mean(rounds["critic_loss"]),
            "actor_loss": jnp.mean(rounds["actor_loss"]),
            "q": jnp.mean(rounds["q"]),
            "eval_return": jnp.mean(evaluation["return"]),
            "finite": finite & jnp.all(jnp.isfinite(rounds["critic_loss"])) & jnp.all(jnp.isfinite(rounds["actor_loss"])),
        }
        return state.replace(key=key), metrics

    def advance(state: TrainState, n_periods: int) -> tuple[TrainState, dict]:
        """`n_periods` evaluation periods (static): metrics stacked over them."""
        return jax.lax.scan(period, state, None, n_periods)

    # --- the start ----------------------------------------------------------------------------
    def init(key: jax.Array, hparams: HyperParams | None = None) -> TrainState:
        hparams = HyperParams.from_config(config) if hparams is None else hparams
        key, key_net, key_env = jax.random.split(key, 3)
        actor, critic = networks.init(key_net)
        obs, env_state = venv.reset(key_env)
        example = example_transition(actor, obs[0])
        state = TrainState(
            actor=actor,
            critic=critic,
            target_actor=actor,
            target_critic=critic,
            actor_opt=opt_init(actor, networks.actor_per_agent),
            critic_opt=opt_init(critic, networks.critic_per_agent),
            buffer=buffer.init(example),
            env_state=env_state,
            obs=obs,
            carry=batched_carry(config.n_envs),
            noise=jnp.zeros((config.n_envs, n, action_size)),
            episode_return=jnp.zeros((config.n_envs,)),
            key=key,
            hparams=hparams,
            steps=jnp.zeros((), jnp.int32),
            episodes=jnp.zeros((), jnp.int32),
            updates=jnp.zeros((), jnp.int32),
        )
        state, _ = collect(state, derived.warmup_steps)
        return state

    return Trainer(
        config=config,
        derived=derived,
        env=env,
        venv=venv,
        networks=networks,
        head=head,
        buffer=buffer,
        init=init,
        advance=advance,
        collect=collect,
        update=update,
        update_critic=update_critic,
        update_actor=update_actor,
        update_targets=update_targets,
        evaluate=evaluate,
        greedy_policy=greedy_policy,
    )


def make_train(config: TrainConfig) -> Callable[..., tuple[TrainState, dict]]:
    """`train(key, hparams=None) -> (final TrainState, metrics per evaluation period)`, pure."""
    return make_trainer(config).train
