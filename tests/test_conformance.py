"""Every registered algorithm against the learner's contracts (`marljax.algorithms.common`):
a new algorithm joins by being registered. The toys (tests/toys.py) add what the chapter 3
algorithms do not use: delayed messages, an auxiliary model, sequence replay."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marljax import algorithms, objectives
from marljax.train import make_trainer
from tests import conftest, toys

# Chapter 4's comparison methods run here in make test-slow (TarMAC's and ST-MARL's trainers take
# a minute to compile; toy_delayed and toy_recurrent run their contracts in `make test`), to keep
# `make test` under 15 minutes.
SLOW = {"tarmac", "when2com", "st_marl", "intention_sharing"}
NAMES = [pytest.param(name, marks=pytest.mark.slow) if name in SLOW else name for name in [*algorithms.ALGORITHMS, *toys.TOYS]]
TINY = (
    conftest.TINY.replace(n_agents=3, total_steps=900, learning_starts=300, eval_every=600, buffer_size=1_000)
    .replace(batch_size=16, eval_episodes=2, episode_length=10, actor_hidden=(8,), critic_hidden=(8,), encoder_hidden=(8,))
    .replace(embedding_size=4, context_size=4, memory_size=4, action_hidden=(8,), attention_heads=2)
    .replace(cdc_hidden=(8,), message_size=4, lstm_size=8, grid_points=20)  # CDC's
    .replace(key_size=4, value_size=4, match_size=4)  # TarMAC's, When2Com's
    .replace(intention_size=4, trajectory_key_size=4, model_hidden=(8,))  # Intention Sharing's
)


@pytest.fixture(autouse=True)
def _toys(monkeypatch):
    toys.register(monkeypatch)


_STATES = {}


def warmed_up(name: str, **changes):
    """(trainer, state after the warm-up collection), built once per configuration."""
    config = TINY.replace(algo=name, **changes)
    if config not in _STATES:
        trainer = make_trainer(config)
        _STATES[config] = trainer, jax.jit(trainer.init)(jax.random.key(0))
    return _STATES[config]


def batch_of(trainer, state):
    return jax.jit(trainer.buffer.sample)(state.buffer, jax.random.key(1)).experience


@pytest.mark.parametrize("name", NAMES)
def test_step_and_policy_agree_at_the_stored_context(name):
    trainer, state = warmed_up(name)
    networks = trainer.networks
    act = jax.jit(jax.vmap(networks.step, in_axes=(None, 0, 0, 0)))  # jitted: eager dispatch takes longer than compiling
    out, context, carry = act(state.actor, state.obs, state.carry, state.masks)
    if trainer.learner.replays_sequences:  # the burn-in from stored carries reproduces acting's outputs
        replay = trainer.replay(batch_of(trainer, state))
        last = replay.batch
        again, _, _ = act(state.actor, last.obs, last.carry, last.masks)
        np.testing.assert_allclose(jax.jit(replay.outputs)(state.actor), again, rtol=1e-5, atol=1e-6)
        return
    policy = jax.jit(networks.policy)
    np.testing.assert_allclose(policy(state.actor, state.obs, context, state.masks), out, rtol=1e-5, atol=1e-6)


def test_the_burn_in_sets_the_start_state_and_passes_it_no_gradient():
    """R2D2's burn-in: the trained step's outputs depend on the carry stored at the window's
    start (through the recomputed burn-in) but send it no gradient."""
    trainer, state = warmed_up("toy_recurrent")
    sample = batch_of(trainer, state)
    sample = sample.replace(first=jnp.zeros_like(sample.first))  # no episode restarts the carry inside a window

    @jax.jit
    def outputs(carry):
        return trainer.replay(sample.replace(carry=carry)).outputs(state.actor)

    moved = jax.tree.map(lambda c: c + 1.0, sample.carry)
    assert not np.allclose(outputs(sample.carry), outputs(moved), atol=1e-3)
    grads = jax.jit(jax.grad(lambda carry: jnp.sum(outputs(carry))))(sample.carry)
    assert all(np.all(g == 0) for g in jax.tree.leaves(grads))


@pytest.mark.parametrize("name", NAMES)
def test_carry_and_context_keep_their_shapes_and_step_traces_once(name):
    trainer, state = warmed_up(name)
    networks, n = trainer.networks, trainer.env.n_agents
    chex.clear_trace_counter()  # algorithms built by one factory share its step's code
    step = jax.jit(chex.assert_max_traces(networks.step, n=1))
    obs, carry = state.obs[0], networks.init_carry(n, {})
    shapes = None
    for t in range(3):
        out, context, carry = step(state.actor, obs + t, carry, {})
        assert out.shape == (n, trainer.env.action_size)
        assert jax.tree.map(jnp.shape, carry) == jax.tree.map(jnp.shape, networks.init_carry(n, {}))
        shapes = shapes or jax.tree.map(jnp.shape, context)
        assert jax.tree.map(jnp.shape, context) == shapes


def summed_losses(trainer, state, replay, key):
    """(actor loss of actor params, critic loss of critic params), summed over agents, as the
    learner's update minimises them on `replay`."""
    learner, objective = trainer.learner, trainer.learner.algorithm.objective
    networks, head, hparams = learner.networks, learner.head, state.hparams

    def actor_loss(params):
        return jnp.sum(objective.actor_loss(networks, head, replay, params, state.critic, key, hparams))

    def critic_loss(params):
        target = objective.critic_target(networks, head, replay, state.target_actor, state.target_critic, key, hparams)
        return jnp.sum(objectives.critic_loss(networks, replay, params, target)[0])

    return actor_loss, critic_loss


def _every_leaf_moves(grads) -> list[str]:
    """The paths of parameter arrays whose gradient is zero everywhere (or not finite)."""
    bad = []
    for path, g in jax.tree_util.tree_leaves_with_path(grads):
        g = np.asarray(g)
        if not np.all(np.isfinite(g)) or not np.any(g != 0):
            bad.append(jax.tree_util.keystr(path))
    return bad


@pytest.mark.parametrize("name", NAMES)
def test_finite_gradients_reach_every_parameter_group(name):
    trainer, state = warmed_up(name)
    replay = trainer.replay(batch_of(trainer, state))
    key = jax.random.key(2)
    actor_loss, critic_loss = summed_losses(trainer, state, replay, key)
    own, models = objectives.split_models(trainer.networks.auxiliary, state.actor)

    def own_loss(params):  # the actor loss trains the actors' own parameters, not the models inside them
        return actor_loss(objectives.join_models(params, models))

    assert _every_leaf_moves(jax.jit(jax.grad(own_loss))(own)) == [], "actor"  # message heads included
    assert _every_leaf_moves(jax.jit(jax.grad(critic_loss))(state.critic)) == [], "critic"
    for model in trainer.networks.auxiliary:
        model_grad = jax.jit(jax.grad(lambda p, model=model: model.loss({**state.actor, model.name: p}, replay, key)[0]))
        grads = model_grad(models[model.name])
        assert _every_leaf_moves(grads) == [], model.name


@pytest.mark.slow  # compiles a trainer per toy
def test_the_toys_train_with_masks_and_sequences():
    for name in toys.TOYS:
        config = TINY.replace(algo=name, env="fading_cn")
        _, metrics = jax.jit(make_trainer(config).train)(jax.random.key(3))
        assert np.all(metrics["finite"]), name


COUNT_FREE = [
    ("cdc", {}),
    pytest.param("commnet", {"agent_ids": False}, marks=pytest.mark.slow),  # the same contract as CDC's
    pytest.param("tarmac", {}, marks=pytest.mark.slow),  # the delayed contract, which toy_delayed also runs
    pytest.param("when2com", {}, marks=pytest.mark.slow),
    pytest.param("st_marl", {}, marks=pytest.mark.slow),
    pytest.param("toy_delayed", {}, marks=pytest.mark.slow),  # a trainer compiled per toy: make test-slow
    pytest.param("toy_recurrent", {}, marks=pytest.mark.slow),
]


@pytest.mark.parametrize(("name", "changes"), COUNT_FREE)
def test_parameters_independent_of_n_trained_at_3_run_at_6(name, changes):
    config = TINY.replace(algo=name, env="waterworld", n_agents=3, episode_length=10, **changes)
    trainer = make_trainer(config)
    assert trainer.learner.algorithm.agent_count_free(config, config.settings())
    state, _ = jax.jit(trainer.train)(jax.random.key(4))
    six = config.replace(n_agents=6).make_env()
    metrics = jax.jit(lambda actor, key: trainer.evaluate(actor, key, 2, env=six))(state.actor, jax.random.key(5))
    assert metrics["return"].shape == (2,) and np.all(np.isfinite(metrics["return"]))


def test_parameters_that_hold_n_refuse_another_n():
    # Checked before anything is traced: no parameters are needed to be refused.
    waterworld = TINY.replace(algo="maddpg", env="waterworld")
    with pytest.raises(ValueError, match="hold 3 agents with these settings, so they cannot run 4"):
        make_trainer(waterworld).evaluate(None, jax.random.key(0), 2, env=waterworld.replace(n_agents=4).make_env())
    with pytest.raises(ValueError, match="was trained on cn \\(observations of 18"):
        make_trainer(TINY).evaluate(None, jax.random.key(0), 2, env=waterworld.make_env())


def test_an_inactive_agent_gets_no_gradient():
    """MADDPG's per-agent actors and critics on a minibatch in which agent 2 never acts: its
    parameters get exactly zero gradient from both losses, and the others' do not."""
    trainer, state = warmed_up("maddpg", env="fading_cn")
    batch = batch_of(trainer, state)
    inactive = batch.masks["active"].at[:, 2].set(False)
    replay = trainer.replay(batch.replace(masks={"active": inactive}, next_masks={"active": inactive}))
    actor_loss, critic_loss = summed_losses(trainer, state, replay, jax.random.key(2))
    for grads in (jax.grad(actor_loss)(state.actor), jax.grad(critic_loss)(state.critic)):
        for g in jax.tree.leaves(grads):  # per-agent parameters: the agent axis first
            assert np.all(np.asarray(g[2]) == 0) and np.any(np.asarray(g[:2]) != 0)
