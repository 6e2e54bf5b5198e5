"""The learner: seeds, chunking, retracing, traced hyper-parameters, replay contents, bad configs."""

import dataclasses
import functools

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marljax import algorithms
from marljax.config import TrainConfig
from marljax.loggers import scalars
from marljax.sweep import config_keys, config_seeds, evaluation_keys, seed_keys
from marljax.train import HyperParams, make_trainer


@pytest.fixture(scope="module")
def trainer(tiny):
    return make_trainer(tiny)


@pytest.fixture(scope="module")
def train(trainer):
    return jax.jit(trainer.train)


def plain(tree):
    """Typed keys as their data, so that every leaf compares with numpy."""
    is_key = lambda x: jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key)  # noqa: E731
    return jax.tree.map(lambda x: jax.random.key_data(x) if is_key(x) else x, tree)


def leaves_equal(a, b) -> bool:
    a, b = jax.tree.leaves(plain(a)), jax.tree.leaves(plain(b))
    return len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))


def actor_leaves(state):
    return jax.tree.leaves(state.actor)


def test_same_seed_same_parameters_other_seed_others(train):
    first, _ = train(jax.random.key(0))
    again, _ = train(jax.random.key(0))
    other, _ = train(jax.random.key(1))
    assert leaves_equal(first.actor, again.actor) and leaves_equal(first.critic, again.critic)
    assert not leaves_equal(first.actor, other.actor)


def test_vmapped_seeds_differ_and_repeat(trainer):
    keys = jax.vmap(jax.random.key)(jnp.array([0, 1, 0]))
    states, metrics = jax.jit(jax.vmap(trainer.train))(keys)
    actor = [np.asarray(x) for x in actor_leaves(states)]
    assert all(np.array_equal(x[0], x[2]) for x in actor)  # the same seed twice
    assert not all(np.array_equal(x[0], x[1]) for x in actor)  # a key is never overwritten
    assert metrics["eval_return"].shape == (3, trainer.derived.n_periods)


def test_seed_stride_gives_the_thesis_seeds_and_leaves_the_default_as_it_was(tiny):
    thesis = tiny.replace(seed=1, seeds=5, seed_stride=2000)
    assert config_seeds(thesis) == [1, 2001, 4001, 6001, 8001]  # section 4.3.2
    data = jax.random.key_data
    assert np.array_equal(data(config_keys(thesis)), data(jax.vmap(jax.random.key)(jnp.array([1, 2001, 4001, 6001, 8001]))))
    folded = jax.vmap(lambda seed: jax.random.fold_in(jax.random.key(seed), 1))(jnp.array([1, 2001, 4001, 6001, 8001]))
    assert np.array_equal(data(evaluation_keys(1, 5, 2000)), data(folded))
    # stride 1 (the default): the keys of seed, seed + 1, ... as before the stride existed
    default = tiny.replace(seed=3, seeds=4)
    assert default.seed_stride == 1 and config_seeds(default) == [3, 4, 5, 6]
    assert np.array_equal(data(config_keys(default)), data(jax.vmap(jax.random.key)(jnp.arange(3, 7))))
    assert np.array_equal(data(seed_keys(3, 4)), data(config_keys(default)))
    assert set(scalars({"eval_return": [0.0] * 5}, thesis)) == {f"seed_{s}/eval_return" for s in (1, 2001, 4001, 6001, 8001)} | {
        "mean/eval_return"
    }


def test_chunked_run_ends_with_the_state_of_one_scan(trainer, train):
    whole, _ = train(jax.random.key(2))
    advance = jax.jit(functools.partial(trainer.advance, n_periods=1))
    state = jax.jit(trainer.init)(jax.random.key(2))
    for _ in range(trainer.derived.n_periods):
        state, _ = advance(state)
    assert leaves_equal(state, whole)


def test_the_best_model_is_the_actor_of_the_best_training_period(tiny):
    """`best_actor` is the actor after the period of the highest train_return among periods that
    finished an exploration episode, for each seed of a vmapped sweep. Periods of 50 steps with
    100-step episodes finish episodes every other period; the others report a train_return of 0,
    above every real (negative) CN return, which counting them would pick."""
    config = dataclasses.replace(tiny, eval_every=500, total_steps=4_000)  # 6 periods of 50 steps
    trainer = make_trainer(config)
    advance = jax.jit(jax.vmap(functools.partial(trainer.advance, n_periods=1)))
    state = jax.jit(jax.vmap(trainer.init))(jax.vmap(jax.random.key)(jnp.array([11, 12])))
    actors, returns, episodes = [], [], []
    for _ in range(trainer.derived.n_periods):
        state, metrics = advance(state)
        actors.append(jax.tree.map(np.asarray, state.actor))
        returns.append(np.asarray(metrics["train_return"])[:, 0])
        episodes.append(np.asarray(metrics["episodes"])[:, 0])
    returns, episodes = np.stack(returns, axis=1), np.stack(episodes, axis=1)  # [seeds, periods]
    finished = np.diff(episodes, axis=1, prepend=config.n_envs) > 0  # the warm-up ends one episode per environment
    assert finished.any(axis=1).all() and not finished.all(axis=1).any()
    assert (returns[~finished] == 0).all() and (returns[finished] < 0).all()  # counting the empty ones would pick them
    for seed in range(2):
        best = int(np.argmax(np.where(finished[seed], returns[seed], -np.inf)))
        expected = jax.tree.map(lambda x, seed=seed: x[seed], actors[best])
        assert leaves_equal(jax.tree.map(lambda x, seed=seed: x[seed], state.best_actor), expected)
        assert float(state.best_return[seed]) == returns[seed, best]
    assert not leaves_equal(state.best_actor, state.actor)  # here the best is not the last period's


@pytest.mark.slow  # compiles one trainer per chunking
def test_updates_per_round_chunks_the_schedule(tiny):
    """A period is collections of K x update_every transitions, each followed by K update
    rounds, composed by hand; with K = 1 the thesis's loop (one round per update_every
    transitions) bit for bit. K = 2 ends the period with the same counts and other parameters."""
    ends = {}
    for k in (1, 2):
        trainer = make_trainer(dataclasses.replace(tiny, updates_per_round=k))
        start = jax.jit(trainer.init)(jax.random.key(8))
        period, _ = jax.jit(functools.partial(trainer.advance, n_periods=1))(start)

        def collection(state, _, k=k, trainer=trainer):
            state, _ = trainer.collect(state, k * tiny.update_every // tiny.n_envs)
            for _ in range(k):
                state, _ = trainer.update(state)
            return state, None

        n_collections = tiny.eval_every // (k * tiny.update_every)
        by_hand, _ = jax.jit(lambda s, n=n_collections: jax.lax.scan(collection, s, None, n))(start)
        # The key differs by the evaluation's split; the best actor is the period's own bookkeeping
        # (train.keep_best, tested above), which collections and updates by hand do not do.
        period_state = period.replace(key=by_hand.key, best_actor=by_hand.best_actor, best_return=by_hand.best_return)
        if k == 1:
            assert leaves_equal(period_state, by_hand)
        else:  # its rounds unrolled here, a scan in the learner: equal up to float rounding
            chex.assert_trees_all_close(plain(period_state), plain(by_hand), atol=1e-6)
        ends[k] = period
    for count in ("steps", "updates", "episodes"):
        assert int(getattr(ends[1], count)) == int(getattr(ends[2], count)), count
    assert int(ends[2].updates) == tiny.eval_every // tiny.update_every
    assert not leaves_equal(ends[1].actor, ends[2].actor)


def test_update_traces_once(trainer):
    update = jax.jit(chex.assert_max_traces(lambda state: trainer.update(state), n=1))
    state = jax.jit(trainer.init)(jax.random.key(3))
    state, metrics = update(state)
    state, metrics = update(state)
    assert int(state.updates) == 2 and np.isfinite(float(metrics["critic_loss"]))


def test_learning_rate_is_a_traced_sweep(tiny, trainer):
    base = HyperParams.from_config(tiny)
    rates = jnp.array([1e-4, 1e-2])
    hparams = jax.tree.map(lambda x: jnp.full((2,), x), base).replace(lr_actor=rates)
    states, _ = jax.jit(jax.vmap(trainer.train, in_axes=(None, 0)))(jax.random.key(4), hparams)
    np.testing.assert_allclose(states.hparams.lr_actor, rates)
    initial = jax.jit(trainer.init)(jax.random.key(4))
    pairs = zip(actor_leaves(states), actor_leaves(initial))
    moved = np.array([np.abs(x - y[None]).reshape(2, -1).max(axis=1) for x, y in pairs])
    assert moved[:, 1].max() > 10 * moved[:, 0].max()  # the larger rate moved the actors further


def test_replay_keeps_the_last_observation_of_an_episode(tiny):
    """With 5-step episodes, the transition that ends one stores its true last observation
    (not the next episode's first) and is not terminal."""
    config = dataclasses.replace(tiny, episode_length=5)
    state = jax.jit(make_trainer(config).init)(jax.random.key(5))
    data = jax.tree.map(lambda x: np.asarray(x[0, : config.learning_starts]), state.buffer.experience)
    n_envs = config.n_envs
    per_env = jax.tree.map(lambda x: x.reshape((-1, n_envs) + x.shape[1:]), data)  # [time, env, ...]
    ends = np.arange(per_env.obs.shape[0]) % 5 == 4
    following = per_env.obs[1:]
    same = np.all(np.isclose(per_env.next_obs[:-1], following), axis=(-1, -2))  # [time - 1, env]
    assert same[~ends[:-1]].all() and not same[ends[:-1]].any()
    assert not per_env.terminated.any()


@pytest.mark.parametrize("noise", ["ou", "gaussian"])
def test_continuous_actions_and_their_noise(tiny, noise):
    config = dataclasses.replace(tiny, continuous=True, total_steps=3_000, noise=noise)
    state, metrics = jax.jit(make_trainer(config).train)(jax.random.key(6))
    actions = np.asarray(state.buffer.experience.action[0, :1000])
    assert actions.shape[-1] == 2 and np.abs(actions).max() <= 1.0 and actions.std() > 0.1
    assert np.isfinite(metrics["eval_return"]).all()


@pytest.mark.parametrize(
    "change, message",
    [
        ({"env": "spread"}, "unknown environment 'spread'; available: cn, po_cn"),
        ({"algo": "qmix"}, "unknown algorithm 'qmix'; available: ddpg, maddpg, ma_maddpg"),
        ({"batch_size": 6_000}, r"batch_size \(6000\) must not exceed buffer_size \(5000\)"),
        ({"lr_actor": 0.0}, "lr_actor must be > 0, got 0.0"),
        ({"lr_critic": -1e-3}, "lr_critic must be > 0"),
        ({"episode_length": 0}, r"max_steps \(episode length\) must be >= 1, got 0"),
        ({"n_agents": 0}, "n_agents must be an integer in 1..32"),
        ({"update_every": 105}, r"update_every \(105\) must be a multiple of n_envs \(10\)"),
        ({"updates_per_round": 0}, "updates_per_round must be an integer >= 1, got 0"),
        (
            {"updates_per_round": 2, "eval_every": 1100, "total_steps": 3200},
            r"eval_every \(1100\) must be a multiple of updates_per_round x update_every = 2 x 100 \(200\)",
        ),
        ({"learning_starts": 100, "batch_size": 128}, r"learning_starts \(100\) must be at least batch_size \(128\)"),
        ({"total_steps": 2_000}, "total_steps .* must exceed learning_starts"),
        ({"total_steps": 4_000}, r"total_steps - learning_starts \(3000\) must be a multiple of eval_every \(2000\)"),
        ({"gamma": 1.5}, r"gamma must be in \[0.0, 1.0\]"),
        ({"tau": 0.0}, "tau must be > 0"),
        ({"actor_hidden": ()}, "actor_hidden must be a non-empty tuple"),
        ({"critic_hidden": (64, 0)}, "critic_hidden must be a non-empty tuple of positive layer sizes"),
        ({"noise": "pink"}, "noise must be 'ou' or 'gaussian'"),
        ({"seeds": 0}, "seeds must be an integer >= 1, got 0"),
        ({"seed_stride": 0}, "seed_stride must be an integer >= 1, got 0"),
        ({"seed": 1, "seeds": 3, "seed_stride": 2**30}, "the last seed, seed \\+ seed_stride x \\(seeds - 1\\) = 2147483649"),
    ],
)
def test_bad_configs_fail_before_compiling(tiny, change, message):
    with pytest.raises(ValueError, match=message):
        make_trainer(dataclasses.replace(tiny, **change))


def test_an_algorithm_refuses_an_action_type_it_lacks(tiny, monkeypatch):
    maddpg = algorithms.get("maddpg")
    continuous_only = dataclasses.replace(maddpg, name="cont_only", action_kinds=("continuous",))
    monkeypatch.setitem(algorithms.ALGORITHMS, "cont_only", continuous_only)
    with pytest.raises(ValueError, match="cont_only supports continuous actions only; cn is discrete"):
        make_trainer(dataclasses.replace(tiny, algo="cont_only"))


SMALL_COMMUNICATION = {"encoder_hidden": (16,), "embedding_size": 8, "context_size": 8, "memory_size": 8, "action_hidden": (16,)}


@pytest.mark.parametrize(
    ("name", "changes"),
    [
        ("ddpg", {"share_params": True}),
        ("ma_maddpg", {}),
        ("md_maddpg", SMALL_COMMUNICATION),
        ("md_maddpg", {**SMALL_COMMUNICATION, "share_params": True, "continuous": True}),
        ("commnet", {"continuous": True}),
        ("maac", {"attention_heads": 2}),
    ],
)
def test_every_algorithm_trains(tiny, name, changes):
    config = tiny.replace(algo=name, total_steps=3_000, **changes)
    trainer = make_trainer(config)
    state, metrics = jax.jit(trainer.train)(jax.random.key(7))
    assert np.isfinite(metrics["critic_loss"]).all() and np.isfinite(metrics["actor_loss"]).all(), name
    assert np.isfinite(metrics["eval_return"]).all(), name


def test_the_config_defaults_are_the_thesis_settings():
    config = TrainConfig()
    assert (config.lr_critic, config.lr_actor, config.gamma, config.tau) == (1e-3, 1e-4, 0.95, 0.01)
    assert (config.buffer_size, config.batch_size, config.update_every, config.grad_clip) == (10**6, 1024, 100, 0.5)
    assert (config.ou_theta, config.ou_sigma) == (0.15, 0.3)
    assert config.total_steps == 60_000 * 100
    make_trainer(config)  # the defaults are a valid schedule
