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


def test_presets_set_the_team_size():
    """`make(name, preset=...)` picks a team size from the class's `presets`."""
    assert envs.make("navigation_control", preset="scalable").n_agents == 10
    assert envs.make("navigation_control", preset="basic", auto_reset=False, max_steps=30).n_agents == 3
    with pytest.raises(ValueError, match=r"unknown preset 'large'; allowed: basic \(3 agents\), scalable \(10 agents\)"):
        envs.make("navigation_control", preset="large")
    with pytest.raises(ValueError, match="either preset or n_agents, not both"):
        envs.make("navigation_control", preset="basic", n_agents=3)
    with pytest.raises(ValueError, match="cn has no presets; set n_agents instead"):
        envs.make("cn", preset="basic")


def test_overrides_reach_the_default_params():
    env = envs.make("cn", n_agents=4, max_steps=25, dt=0.05, vision_radius=0.5)
    params = env.default_params
    assert env.n_agents == 4 and params.max_steps == 25 and params.physics.dt == 0.05 and params.vision_radius == 0.5
    assert envs.make("po_cn").default_params.vision_radius == 0.6
    assert envs.make("sync_cn", sync_bonus=3.0).default_params.sync_bonus == 3.0


@pytest.mark.parametrize(
    "name, setting, message",
    [
        ("cn", {"n_agents": 0}, r"n_agents must be an integer in 1\.\.32 \(.*\), got 0"),
        ("cn", {"n_agents": -2}, "n_agents must be an integer in 1..32"),
        ("cn", {"n_agents": 2.5}, r"n_agents must be an integer in 1\.\.32 \(.*\), got 2.5"),
        ("cn", {"n_agents": True}, "n_agents must be an integer"),
        ("sync_cn", {"n_agents": 1}, "n_agents must be an integer in 2..32"),
        ("swapping_cn", {"n_agents": 1}, "n_agents must be an integer in 2..32"),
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
    with pytest.raises(ValueError, match=r"VecEnv actions must have shape \(4, 3\) \(integers in 0..4\), got \(3, 4\)"):
        vec.step(jax.random.key(0), state, jnp.zeros((3, 4), jnp.int32))


def test_validate_checks_every_entry_of_per_environment_params():
    env = envs.make("cn", auto_reset=False)
    params = env.default_params.replace(max_steps=jnp.array([25, 0, 100]))
    with pytest.raises(ValueError, match="max_steps"):
        env.validate(params)
    env.validate(env.default_params.replace(max_steps=jnp.array([25, 50])))


@pytest.mark.parametrize(
    "setting, message",
    [
        ({"max_steps": 2.5}, "max_steps must be an integer, got 2.5"),
        ({"max_steps": True}, "max_steps must be an integer, got True"),
        ({"max_steps": "100"}, "max_steps must be an integer, got '100'"),
        ({"agent_size": "0.1"}, "agent_size must be a number, got '0.1'"),
        ({"dt": None}, "dt must be a number, got None"),
        ({"vision_radius": 1.5}, "unseen_value \\(-1.0\\) must lie outside the visible range"),
    ],
)
def test_wrongly_typed_values_are_refused(setting, message):
    with pytest.raises(ValueError, match=message):
        envs.make("cn", **setting)


def test_terminate_on_completion_must_be_a_bool():
    with pytest.raises(ValueError, match="terminate_on_completion must be True or False, got 1"):
        envs.make("sequential_cn", terminate_on_completion=1)


def test_numpy_integers_are_integers():
    import numpy as np

    env = envs.make("cn", n_agents=np.int64(3))
    assert env.n_agents == 3 and type(env.n_agents) is int
    assert envs.VecEnv(env, np.int64(4)).n_envs == 4


def test_auto_reset_must_be_a_bool():
    with pytest.raises(ValueError, match="auto_reset must be True or False, got 'no'"):
        envs.make("cn", auto_reset="no")


def test_vec_env_refuses_nesting_foreign_states_and_batch_last_methods():
    vec = envs.VecEnv(envs.make("cn"), 4)
    with pytest.raises(ValueError, match="already a VecEnv"):
        envs.VecEnv(vec, 2)
    _, state = envs.VecEnv(envs.make("cn"), 5).reset(jax.random.key(0))
    with pytest.raises(ValueError, match=r"VecEnv of 4 environments got a state of \(5,\) ones"):
        vec.step(jax.random.key(0), state, vec.sample_actions(jax.random.key(1)))
    with pytest.raises(AttributeError, match="batch-last methods of the environment are at .env"):
        vec.step_env  # noqa: B018
    assert vec.obs_dim == 18 and vec.name == "cn"
