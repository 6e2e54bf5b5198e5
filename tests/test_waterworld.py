"""Waterworld: captures, poison, encounters, thrust, sensors, walls and the obstacle, on
hand-built states; spawns; bad settings; and a scripted policy far above a random one.

Compilation dominates, so the tests share one environment of each shape and one jitted
step, and pass other settings as (traced) params.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs.waterworld import WaterworldState

ENV = envs.make("waterworld", auto_reset=False)
P = ENV.default_params
STEP = jax.jit(ENV.step)
RESET = jax.jit(ENV.reset, static_argnames="batch_shape")
OBSERVE = jax.jit(ENV.observe)
K = ENV.n_sensors
R_AGENT, R_FOOD, R_POISON = P.agent_size, P.food_size, P.poison_size
BLOCKS = ("obstacle", "wall", "food", "food_speed", "poison", "poison_speed", "pursuer", "pursuer_speed")


def block(obs, name):
    """One feature of every sensor: `[..., N, K]`."""
    i = BLOCKS.index(name)
    return obs[..., i * K : (i + 1) * K]


def hand_state(agents, food=(), poison=(), agent_vel=None, food_vel=None, poison_vel=None, env=ENV):
    """Bodies where the test puts them; the other food and poison parked at rest along the right
    wall, farther than a sensor range from every pursuer the tests place."""
    food = list(food) + [(0.9, 0.08 + 0.1 * i) for i in range(env.n_food - len(food))]
    poison = list(poison) + [(0.96, 0.05 + 0.08 * i) for i in range(env.n_poison - len(poison))]

    def rest(given, like):
        full = np.zeros_like(like)
        if given is not None:
            full[: len(given)] = given
        return jnp.asarray(full)

    agents, food, poison = (np.asarray(x, np.float32) for x in (agents, food, poison))
    return WaterworldState(
        agent_pos=jnp.asarray(agents),
        agent_vel=rest(agent_vel, agents),
        food_pos=jnp.asarray(food),
        food_vel=rest(food_vel, food),
        poison_pos=jnp.asarray(poison),
        poison_vel=rest(poison_vel, poison),
        time=jnp.array(0, jnp.int32),
        food_caught=jnp.array(0, jnp.int32),
        poison_touched=jnp.array(0, jnp.int32),
    )


def still(n=2):
    return jnp.zeros((n, 2))


def step(state, actions=None, params=P, key=0):
    actions = still(state.agent_pos.shape[0]) if actions is None else jnp.asarray(actions, jnp.float32)
    return jax.device_get(STEP(jax.random.key(key), state, actions, params))


# --- food: capture needs n_coop pursuers touching at once -------------------------------------
def test_one_pursuer_touching_food_is_an_encounter_not_a_capture():
    state = hand_state([(0.3, 0.3), (0.3, 0.7)], food=[(0.3 + R_AGENT + R_FOOD - 0.01, 0.3)])
    obs, after, reward, _, info = step(state)
    assert int(info["food"]) == 0
    np.testing.assert_allclose(reward, [P.encounter_reward, 0.0], atol=1e-7)
    np.testing.assert_allclose(after.food_pos[0], state.food_pos[0])  # still there
    np.testing.assert_array_equal(obs[:, -2:], [[1, 0], [0, 0]])  # touching-food flag


def test_two_pursuers_touching_food_capture_it():
    food = (0.3, 0.3)
    state = hand_state([(0.3 - 0.03, 0.3), (0.3 + 0.03, 0.3)], food=[food])
    obs, after, reward, _, info = step(state)
    assert int(info["food"]) == 1 and int(after.food_caught) == 1
    np.testing.assert_allclose(reward, [P.food_reward, P.food_reward])  # no encounter on a capture
    # The food respawned at a free position: inside the walls, clear of the obstacle and the pursuers.
    new = after.food_pos[0]
    assert not np.allclose(new, food)
    assert np.all((new >= R_FOOD) & (new <= 1 - R_FOOD))
    assert np.linalg.norm(new - [P.obstacle_x, P.obstacle_y]) > P.obstacle_size + 2 * R_FOOD
    assert np.all(np.linalg.norm(after.agent_pos - new, axis=1) > P.spawn_clearance)
    assert np.all(np.abs(after.food_vel[0]) <= P.food_speed)
    np.testing.assert_array_equal(obs[:, -2:], [[1, 0], [1, 0]])  # they touched it this step
    np.testing.assert_allclose(after.food_pos[1:], state.food_pos[1:])  # the others stay


def test_capture_threshold_is_n_coop():
    state = hand_state([(0.3, 0.3), (0.3, 0.7)], food=[(0.3, 0.3)])
    _, after, reward, _, info = step(state, params=P.replace(n_coop=1))  # one is enough
    assert int(info["food"]) == 1
    np.testing.assert_allclose(reward, [P.food_reward, 0.0])
    three = envs.make("waterworld", n_agents=3, n_coop=3, auto_reset=False)
    state = hand_state([(0.28, 0.3), (0.32, 0.3), (0.3, 0.7)], food=[(0.3, 0.3)], env=three)
    _, _, reward, _, info = jax.jit(three.step)(jax.random.key(0), state, still(3))
    assert int(info["food"]) == 0  # two of three
    np.testing.assert_allclose(reward, [P.encounter_reward, P.encounter_reward, 0.0], atol=1e-7)


def test_food_out_of_reach_is_not_touched():
    gap = R_AGENT + R_FOOD + 0.002
    state = hand_state([(0.3 - gap, 0.3), (0.3 + gap, 0.3)], food=[(0.3, 0.3)])
    _, _, reward, _, info = step(state)
    assert int(info["food"]) == 0
    np.testing.assert_allclose(reward, 0.0)


# --- poison ------------------------------------------------------------------------------------
def test_poison_costs_each_pursuer_that_touches_it_and_respawns():
    poison = (0.7, 0.2)
    state = hand_state([(0.7, 0.2 + R_AGENT), (0.3, 0.8)], poison=[poison])
    obs, after, reward, _, info = step(state)
    assert int(info["poison"]) == 1 and int(after.poison_touched) == 1
    np.testing.assert_allclose(reward, [-P.poison_penalty, 0.0])
    np.testing.assert_array_equal(obs[:, -2:], [[0, 1], [0, 0]])  # touched-poison flag
    new = after.poison_pos[0]
    assert not np.allclose(new, poison)
    assert np.all(np.linalg.norm(after.agent_pos - new, axis=1) > P.spawn_clearance)
    # Two pursuers on one poison: both pay, and it counts twice.
    state = hand_state([(0.7, 0.2 + R_AGENT), (0.7, 0.2 - R_AGENT)], poison=[poison])
    _, _, reward, _, info = step(state)
    assert int(info["poison"]) == 2
    np.testing.assert_allclose(reward, [-P.poison_penalty, -P.poison_penalty])


def test_shared_reward_with_local_ratio_zero():
    state = hand_state([(0.7, 0.2), (0.3, 0.8)], poison=[(0.7, 0.2)])
    _, _, reward, _, _ = step(state, params=P.replace(local_ratio=0.0))
    np.testing.assert_allclose(reward, [-P.poison_penalty / 2] * 2)


# --- thrust ------------------------------------------------------------------------------------
def test_thrust_is_added_to_the_velocity_capped_and_penalised():
    state = hand_state([(0.3, 0.3), (0.3, 0.7)], agent_vel=[(0.0, 0.0), (0.1, 0.0)])
    actions = jnp.array([[1.0, 1.0], [-0.2, 0.0]])
    _, after, reward, _, _ = step(state, actions)
    # Pursuer 0: thrust (0.5, 0.5) capped to norm 0.5, velocity clipped to 0.2 per axis.
    np.testing.assert_allclose(after.agent_vel[0], [P.max_speed, P.max_speed], atol=1e-7)
    np.testing.assert_allclose(after.agent_pos[0], np.array([0.3, 0.3]) + P.max_speed * P.dt, atol=1e-6)
    # Pursuer 1: 0.1 - 0.2 * 0.5 = 0: it stops.
    np.testing.assert_allclose(after.agent_vel[1], [0.0, 0.0], atol=1e-7)
    np.testing.assert_allclose(reward, [-P.thrust_penalty * P.max_accel, -P.thrust_penalty * 0.1], atol=1e-6)


# --- walls and the obstacle --------------------------------------------------------------------
def test_walls_reflect():
    x = 1 - R_FOOD - 0.002
    state = hand_state(
        [(R_AGENT + 0.005, 0.3), (0.3, 0.7)], food=[(x, 0.2)], poison=[(0.2, R_POISON + 0.001)],
        agent_vel=[(-0.2, 0.0)], food_vel=[(0.09, 0.03)], poison_vel=[(0.0, -0.06)],
    )  # fmt: skip
    _, after, *_ = step(state)
    # Food: it would cross x = 1 - r by 0.09 dt - 0.002, and is mirrored back by as much.
    overshoot = x + 0.09 * P.dt - (1 - R_FOOD)
    np.testing.assert_allclose(after.food_pos[0], [1 - R_FOOD - overshoot, 0.2 + 0.03 * P.dt], atol=1e-6)
    np.testing.assert_allclose(after.food_vel[0], [-0.09, 0.03], atol=1e-7)
    overshoot = R_POISON - (R_POISON + 0.001 - 0.06 * P.dt)
    np.testing.assert_allclose(after.poison_pos[0], [0.2, R_POISON + overshoot], atol=1e-6)
    np.testing.assert_allclose(after.poison_vel[0], [0.0, 0.06], atol=1e-7)
    overshoot = R_AGENT - (R_AGENT + 0.005 - 0.2 * P.dt)
    np.testing.assert_allclose(after.agent_pos[0], [R_AGENT + overshoot, 0.3], atol=1e-6)
    np.testing.assert_allclose(after.agent_vel[0], [0.2, 0.0], atol=1e-7)


def test_the_obstacle_reflects():
    reach = P.obstacle_size + R_FOOD
    start = (0.5 - reach - 0.001, 0.5)  # just left of the obstacle, moving right into it
    state = hand_state([(0.2, 0.2), (0.2, 0.8)], food=[start], food_vel=[(0.09, 0.0)])
    _, after, *_ = step(state)
    depth = start[0] + 0.09 * P.dt - (0.5 - reach)
    np.testing.assert_allclose(after.food_pos[0], [0.5 - reach - depth, 0.5], atol=1e-6)
    np.testing.assert_allclose(after.food_vel[0], [-0.09, 0.0], atol=1e-7)
    # A glancing hit reverses the normal component (the normal where the move ended) and keeps
    # the tangential one; the body ends outside, as deep out as it went in.
    angle = np.deg2rad(30.0)
    start = np.array([0.5, 0.5]) + (reach + 0.0005) * np.array([-np.cos(angle), np.sin(angle)])
    velocity = np.array([0.08, 0.0])
    state = hand_state([(0.2, 0.2), (0.2, 0.8)], food=[start], food_vel=[velocity])
    _, after, *_ = step(state)
    moved = start + velocity * P.dt
    normal = (moved - 0.5) / np.linalg.norm(moved - 0.5)
    np.testing.assert_allclose(after.food_vel[0], velocity - 2 * (velocity @ normal) * normal, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(after.food_pos[0] - 0.5), 2 * reach - np.linalg.norm(moved - 0.5), atol=1e-6)


# --- sensors -----------------------------------------------------------------------------------
def test_sensor_readings_by_hand():
    """Pursuer at (0.3, 0.5): food 0.1 along ray 0 (+x), the obstacle's surface 0.2 along it,
    another pursuer 0.12 along ray 4 (48 degrees); sensors 12 degrees apart."""
    me = np.array([0.3, 0.5])
    ray4 = np.array([np.cos(np.deg2rad(48)), np.sin(np.deg2rad(48))])
    other = me + 0.12 * ray4
    state = hand_state([me, other], food=[(0.4, 0.5)], agent_vel=[(0.0, 0.0), (0.1, 0.0)], food_vel=[(-0.05, 0.0)])
    obs = np.asarray(OBSERVE(state, jnp.zeros(2, bool), jnp.zeros(2, bool), P))[0]
    rng = P.sensor_range
    # Food, radius 0.03, centre 0.1 ahead on ray 0: the ray enters it at 0.07.
    expected = np.ones(K)
    expected[0] = 0.07 / rng
    for k in (1, K - 1):  # 12 degrees off: the centre is 0.1 sin 12 from the ray, which still cuts the food
        off = 0.1 * np.sin(np.deg2rad(12))
        expected[k] = (0.1 * np.cos(np.deg2rad(12)) - np.sqrt(R_FOOD**2 - off**2)) / rng
    np.testing.assert_allclose(block(obs, "food"), expected, atol=1e-5)  # rays 2 and K - 2 miss it
    speed = np.zeros(K)
    for k in (0, 1, K - 1):  # relative velocity (-0.05, 0) along the ray, over 0.1 + 0.2
        speed[k] = -0.05 * np.cos(np.deg2rad(12 * k)) / (P.food_speed + P.max_speed)
    np.testing.assert_allclose(block(obs, "food_speed"), speed, atol=1e-6)
    # The obstacle (radius 0.1, centre 0.2 ahead): entered at 0.1 on ray 0 (the food does not hide it).
    assert block(obs, "obstacle")[0] == pytest.approx(0.1 / rng, abs=1e-5)
    assert block(obs, "obstacle")[K // 2] == 1.0  # behind: nothing
    # The other pursuer, radius 0.015, 0.12 along ray 4, moving at (0.1, 0).
    assert block(obs, "pursuer")[4] == pytest.approx((0.12 - R_AGENT) / rng, abs=1e-5)
    assert block(obs, "pursuer_speed")[4] == pytest.approx(0.1 * ray4[0] / (2 * P.max_speed), abs=1e-6)
    assert np.sum(block(obs, "pursuer") < 1) == 1 and np.sum(block(obs, "pursuer_speed") != 0) == 1
    np.testing.assert_array_equal(block(obs, "poison"), 1.0)  # all parked out of range
    np.testing.assert_array_equal(block(obs, "poison_speed"), 0.0)
    np.testing.assert_array_equal(block(obs, "wall"), 1.0)  # 0.3 from the nearest wall


def test_wall_sensors_by_hand():
    state = hand_state([(0.1, 0.5), (0.5, 0.95)])
    obs = np.asarray(OBSERVE(state, jnp.zeros(2, bool), jnp.zeros(2, bool), P))
    walls = block(obs, "wall")
    rng = P.sensor_range
    assert walls[0, K // 2] == pytest.approx(0.1 / rng)  # straight at x = 0
    assert walls[0, K // 2 + 1] == pytest.approx(0.1 / np.cos(np.deg2rad(12)) / rng, rel=1e-5)
    assert walls[0, 0] == 1.0  # 0.9 to x = 1
    # Pursuer 1, 0.05 below y = 1: ray at 84 degrees is 0.05 / sin 84 from it.
    assert walls[1, 7] == pytest.approx(0.05 / np.sin(np.deg2rad(84)) / rng, rel=1e-5)
    assert walls[1, 0] == 1.0


def test_inside_a_circle_every_ray_reads_zero():
    state = hand_state([(0.3, 0.3), (0.3, 0.7)], food=[(0.3 + 0.01, 0.3)])
    obs = np.asarray(OBSERVE(state, jnp.zeros(2, bool), jnp.zeros(2, bool), P))
    np.testing.assert_array_equal(block(obs, "food")[0], 0.0)


def test_ray_casting_matches_a_march_along_each_ray():
    """Random states: each food reading against points marched along the ray every 1e-4."""
    _, state = RESET(jax.random.key(5))
    # Crowd the food around the pursuers, so that many rays see some.
    food = np.asarray(state.agent_pos)[np.arange(ENV.n_food) % 2] + np.random.default_rng(0).uniform(-0.2, 0.2, (ENV.n_food, 2))
    state = state.replace(food_pos=jnp.asarray(np.clip(food, 0.05, 0.95), jnp.float32))
    obs = np.asarray(OBSERVE(state, jnp.zeros(2, bool), jnp.zeros(2, bool), P))
    t = np.arange(0, P.sensor_range + 1e-9, 1e-4)
    angles = 2 * np.pi * np.arange(K) / K
    dirs = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    seen = 0
    for i, pos in enumerate(np.asarray(state.agent_pos)):
        points = pos + t[None, :, None] * dirs[:, None]  # [K, T, 2]
        inside = np.linalg.norm(points[:, :, None] - np.asarray(state.food_pos)[None, None], axis=3) < R_FOOD  # [K, T, F]
        hit = inside.any(axis=2)
        marched = np.where(hit.any(axis=1), t[np.argmax(hit, axis=1)] / P.sensor_range, 1.0)
        np.testing.assert_allclose(block(obs, "food")[i], marched, atol=1e-3)
        seen += int(hit.any(axis=1).sum())
    assert seen >= 10


def test_a_lone_pursuer_senses_no_other():
    solo = envs.make("waterworld", n_agents=1, n_coop=1, n_sensors=8, auto_reset=False)
    obs, _ = jax.jit(solo.reset)(jax.random.key(0))
    assert obs.shape == (1, 8 * 8 + 2) == (1, solo.obs_dim)
    i = BLOCKS.index("pursuer") * 8
    np.testing.assert_array_equal(obs[0, i : i + 8], 1.0)
    np.testing.assert_array_equal(obs[0, i + 8 : i + 16], 0.0)


# --- shapes and spawns -------------------------------------------------------------------------
def test_observation_shapes():
    assert ENV.obs_dim == 8 * 30 + 2 == 242 and ENV.action_shape == (2, 2) and ENV.continuous
    obs, state = RESET(jax.random.key(0), batch_shape=(3,))  # trailing-batch layout
    assert obs.shape == (2, 242, 3) and state.food_pos.shape == (5, 2, 3) and state.poison_pos.shape == (10, 2, 3)
    venv = envs.VecEnv(ENV, 3)

    @jax.jit
    def run(key):
        obs, state = venv.reset(key)
        return venv.step(key, state, venv.sample_actions(key))[0]

    obs = np.asarray(run(jax.random.key(1)))
    assert obs.shape == (3, 2, 242)
    distances = np.concatenate([block(obs, name) for name in BLOCKS if not name.endswith("speed")], axis=-1)
    speeds = np.concatenate([block(obs, name) for name in BLOCKS if name.endswith("speed")], axis=-1)
    assert np.all((distances >= 0) & (distances <= 1)) and np.all(np.abs(speeds) <= np.sqrt(2))
    assert np.all(np.isin(obs[..., -2:], [0.0, 1.0]))


def test_spawns_are_free():
    obs, state = RESET(jax.random.key(0), batch_shape=(256,))
    centre = np.array([P.obstacle_x, P.obstacle_y])[:, None]
    agents = np.asarray(state.agent_pos)
    for pos, radius in ((state.agent_pos, R_AGENT), (state.food_pos, R_FOOD), (state.poison_pos, R_POISON)):
        pos = np.asarray(pos)
        assert np.all((pos >= radius) & (pos <= 1 - radius))
        assert np.all(np.linalg.norm(pos - centre, axis=1) > P.obstacle_size + 2 * radius)
    for pos in (state.food_pos, state.poison_pos):
        gaps = np.linalg.norm(np.asarray(pos)[:, None] - agents[None], axis=2)
        assert np.all(gaps > P.spawn_clearance)
    assert np.all(np.abs(np.asarray(state.food_vel)) <= P.food_speed) and np.any(np.asarray(state.food_vel) != 0)
    np.testing.assert_array_equal(np.asarray(obs)[:, -2:], 0.0)  # nothing touched at the start


def test_scene():
    _, state = RESET(jax.random.key(0))
    scene = ENV.scene(jax.device_get(state), P)
    assert scene.walled and scene.square == (0.0, 0.0, 1.0, 1.0)
    colors = [c.color for c in scene.circles]
    from envs.waterworld.waterworld import FOOD_COLOR, POISON_COLOR

    assert colors.count(FOOD_COLOR) == ENV.n_food and colors.count(POISON_COLOR) == ENV.n_poison
    assert [c.radius for c in scene.circles if c.dashed] == [P.sensor_range] * ENV.n_agents
    assert "food 0" in scene.caption and "poison 0" in scene.caption


# --- settings ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "setting, message",
    [
        ({"continuous": False}, "actions are continuous only .* continuous must be True, got False"),
        ({"n_agents": 0}, r"n_agents must be an integer in 1\.\.64 \(.*\), got 0"),
        ({"n_agents": 1.5}, "n_agents must be an integer in 1..64"),
        ({"n_sensors": 0}, "n_sensors must be an integer >= 1, got 0"),
        ({"n_food": 0}, "n_food must be an integer >= 1"),
        ({"n_poison": -1}, "n_poison must be an integer >= 1"),
        ({"n_coop": 0}, "n_coop .* must be in 1..n_agents = 1..2, got 0"),
        ({"n_coop": 3}, "n_coop .* must be in 1..n_agents = 1..2, got 3"),
        ({"n_agents": 1}, "n_coop .* must be in 1..n_agents = 1..1, got 2"),
        ({"n_coop": 1.5}, "n_coop must be an integer, got 1.5"),
        ({"sensor_range": 0.0}, "sensor_range must be > 0, got 0.0"),
        ({"sensor_range": -0.2}, "sensor_range must be > 0"),
        ({"agent_size": 0.0}, "agent_size .* must be in \\(0, 0.5\\)"),
        ({"food_size": 0.6}, "food_size .* must be in \\(0, 0.5\\)"),
        ({"obstacle_x": 1.5}, "obstacle_x must be in \\[0, 1\\]"),
        ({"max_speed": 0.0}, "max_speed must be > 0"),
        ({"dt": 0.0}, "dt must be > 0"),
        ({"poison_penalty": -1.0}, "poison_penalty must be >= 0 \\(penalties are subtracted\\)"),
        ({"local_ratio": 2.0}, "local_ratio must be in \\[0, 1\\]"),
        ({"max_steps": 0}, "max_steps \\(episode length\\) must be >= 1"),
        ({"radius": 0.1}, "unknown setting.*radius.*allowed:.*agent_size"),
    ],
)
def test_bad_settings_are_refused(setting, message):
    with pytest.raises(ValueError, match=message):
        envs.make("waterworld", **setting)


def test_settings_reach_the_environment():
    env = envs.make("waterworld", n_agents=3, n_coop=3, n_sensors=12, n_food=2, sensor_range=0.3, max_steps=50)
    assert (env.n_agents, env.n_sensors, env.n_food, env.obs_dim) == (3, 12, 2, 98)
    assert env.default_params.n_coop == 3 and env.default_params.sensor_range == 0.3
    assert env.table_metrics == ("food", "poison") and dict(env.metrics).keys() == {"food", "poison"}
    assert dataclasses.replace(env.env, n_poison=4).n_poison == 4


# --- the scripted reference policy -------------------------------------------------------------
def test_scripted_policy_beats_random():
    """200-step episodes: the scripted team captures food and stays clear of poison."""
    env = envs.make("waterworld", max_steps=200)
    key = jax.random.key(0)
    scripted = envs.evaluate(env, key, "scripted", 32)
    random = envs.evaluate(env, key, "random", 32)
    gap = scripted["return"].mean() - random["return"].mean()
    standard_error = np.sqrt(scripted["return"].var() / 32 + random["return"].var() / 32)
    assert gap > 10 * standard_error and gap > abs(random["return"].mean()), (scripted["return"].mean(), random["return"].mean())
    assert scripted["food"].mean() > 5 > random["food"].mean() + 1
    assert scripted["poison"].mean() < random["poison"].mean() / 2
