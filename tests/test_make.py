"""The registry and bad input: clear errors that say what is allowed."""

import jax
import jax.numpy as jnp
import pytest

import envs


def test_names_lists_the_chapter_3_tasks():
    assert {"cn", "po_cn", "sync_cn", "sequential_cn", "swapping_cn"} <= set(envs.names())


def test_unknown_name_lists_the_available_ones():
    with pytest.raises(ValueError, match="unknown environment 'spread'.*available: cn, po_cn"):
        envs.make("spread")


def test_unknown_setting_lists_the_allowed_ones():
    with pytest.raises(ValueError, match="unknown setting.*n_agent\\b.*allowed: continuous, n_agents"):
        envs.make("cn", n_agent=3)
    with pytest.raises(ValueError, match="unknown setting.*sync_bonus"):
        envs.make("cn", sync_bonus=2.0)  # a Sync CN parameter is not a CN one


def test_overrides_reach_the_default_params():
    env = envs.make("cn", n_agents=4, max_steps=25, dt=0.05, vision_radius=0.5)
    params = env.default_params
    assert env.n_agents == 4 and params.max_steps == 25 and params.physics.dt == 0.05 and params.vision_radius == 0.5
    assert envs.make("po_cn").default_params.vision_radius == 0.6
    assert envs.make("sync_cn", sync_bonus=3.0).default_params.sync_bonus == 3.0


@pytest.mark.parametrize(
    "name, setting, message",
    [
        ("cn", {"n_agents": 0}, "n_agents must be an integer >= 1, got 0"),
        ("cn", {"n_agents": -2}, "n_agents must be an integer >= 1"),
        ("cn", {"n_agents": 2.5}, "n_agents must be an integer >= 1, got 2.5"),
        ("cn", {"n_agents": True}, "n_agents must be an integer"),
        ("sync_cn", {"n_agents": 1}, "n_agents must be an integer >= 2"),
        ("swapping_cn", {"n_agents": 1}, "n_agents must be an integer >= 2"),
        ("cn", {"agent_size": -0.1}, "agent_size must be > 0"),
        ("cn", {"landmark_size": 0.0}, "landmark_size must be > 0"),
        ("po_cn", {"vision_radius": 0.0}, "vision_radius must be > 0"),
        ("po_cn", {"vision_radius": -1.0}, "vision_radius must be > 0"),
        ("cn", {"max_steps": 0}, "max_steps \\(episode length\\) must be >= 1, got 0"),
        ("sequential_cn", {"max_steps": -5}, "max_steps"),
        ("cn", {"local_ratio": 1.5}, "local_ratio must be in \\[0, 1\\]"),
        ("cn", {"dt": 0.0}, "dt must be > 0"),
        ("cn", {"damping": 1.0}, "damping must be in \\[0, 1\\)"),
        ("cn", {"occupy_radius": 0.0}, "occupy_radius must be > 0"),
        ("cn", {"continuous": "yes"}, "continuous must be True or False"),
        ("sync_cn", {"sync_bonus": -1.0}, "sync_bonus must be >= 0"),
        ("swapping_cn", {"not_sync_penalty": -1.0}, "not_sync_penalty must be >= 0"),
    ],
)
def test_bad_values_are_refused(name, setting, message):
    with pytest.raises(ValueError, match=message):
        envs.make(name, **setting)


def test_wrong_action_shape_says_the_expected_shape():
    env = envs.make("cn", n_agents=3)
    _, state = env.reset(jax.random.key(0))
    with pytest.raises(ValueError, match=r"actions must have shape \(3,\) \(integers in 0..4\), got \(2,\)"):
        env.step(jax.random.key(0), state, jnp.zeros(2, jnp.int32))
    with pytest.raises(ValueError, match="discrete actions must be integers"):
        env.step(jax.random.key(0), state, jnp.zeros(3))
    with pytest.raises(ValueError, match=r"actions must have shape \(3,\)"):
        jax.jit(env.step)(jax.random.key(0), state, jnp.zeros((3, 2), jnp.int32))
    cont = envs.make("cn", n_agents=3, continuous=True)
    _, state = cont.reset(jax.random.key(0))
    with pytest.raises(ValueError, match=r"shape \(3, 2\) \(continuous forces in \[-1, 1\]\), got \(3,\)"):
        cont.step(jax.random.key(0), state, jnp.zeros(3))


def test_vec_env_checks_its_batch():
    with pytest.raises(ValueError, match="n_envs must be an integer >= 1, got 0"):
        envs.VecEnv(envs.make("cn"), 0)
    vec = envs.VecEnv(envs.make("cn", n_agents=3), 4)
    _, state = vec.reset(jax.random.key(0))
    with pytest.raises(ValueError, match=r"VecEnv actions must have shape \(4, 3\), got \(3, 4\)"):
        vec.step(jax.random.key(0), state, jnp.zeros((3, 4), jnp.int32))


def test_validate_checks_every_entry_of_per_environment_params():
    env = envs.make("cn", auto_reset=False)
    params = env.default_params.replace(max_steps=jnp.array([25, 0, 100]))
    with pytest.raises(ValueError, match="max_steps"):
        env.validate(params)
    env.validate(env.default_params.replace(max_steps=jnp.array([25, 50])))
