"""The chapter 5 drone environment on hand-built states: the wind, the battery, landing,
the collision penalty, moving targets, partial observability; its six conditions; and the
scripted policy against random in every condition, in one program."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs.drones import CONDITIONS, Drones, DroneState

HOVER, ROLL_LEFT, ROLL_RIGHT, PITCH_DOWN, PITCH_UP = range(5)
ENV = Drones(n_agents=3)
PARAMS = ENV.default_params
STEP = jax.jit(ENV.step)


def state(pos, target, vel=None, battery=1.0, landed=False, wind=(0.0, 0.0)) -> DroneState:
    pos = np.asarray(pos, np.float32)
    n = len(pos)
    return DroneState(
        agent_pos=jnp.asarray(pos),
        agent_vel=jnp.zeros((n, 2)) if vel is None else jnp.asarray(vel, jnp.float32),
        battery=jnp.broadcast_to(jnp.asarray(battery, jnp.float32), (n,)),
        target=jnp.asarray(target, jnp.float32),
        landed=jnp.broadcast_to(jnp.asarray(landed), (n,)),
        wind=jnp.asarray(wind, jnp.float32),
        time=jnp.zeros((), jnp.int32),
    )


FAR = [[-3.0, -3.0], [0.0, 0.0], [3.0, 3.0]]  # three drones, far apart
TARGETS = [[-3.0, 3.0], [0.0, 3.0], [3.0, -3.0]]


def step(s, actions, params=PARAMS, key=0):
    return STEP(jax.random.key(key), s, jnp.asarray(actions, jnp.int32), params)


def test_the_wind_moves_a_hovering_drone_by_w_dt():
    """Eq. 5.1: p' = p + (v + w) dt, the wind added to the motion, not to the velocity."""
    _, after, _, _, _ = step(state(FAR, TARGETS, wind=(0.6, -0.8)), [HOVER] * 3)
    np.testing.assert_allclose(after.agent_pos, np.asarray(FAR) + 0.1 * np.array([0.6, -0.8]), atol=1e-6)
    np.testing.assert_allclose(after.agent_vel, 0.0)


def test_the_wind_is_drawn_per_episode_within_max_wind():
    _, s = jax.jit(lambda k: ENV.reset(k, PARAMS.replace(max_wind=0.7), (2000,)))(jax.random.key(0))
    speed = np.hypot(*np.asarray(s.wind))
    direction = np.arctan2(np.asarray(s.wind)[1], np.asarray(s.wind)[0])
    assert speed.max() <= 0.7 + 1e-6 and abs(speed.mean() - 0.35) < 0.02  # U(0, w_max)
    assert abs(np.mean(np.cos(direction))) < 0.05 and abs(np.mean(np.sin(direction))) < 0.05  # any direction


def test_the_battery_drains_with_hovering_and_with_the_force():
    """(hover_drain + thrust_drain |u|) dt: 1e-4 hovering, 5.1e-3 for a full push (|u| = 5)."""
    _, after, _, _, _ = step(state(FAR, TARGETS), [HOVER, ROLL_RIGHT, PITCH_UP])
    np.testing.assert_allclose(after.battery, [1 - 1e-4, 1 - 5.1e-3, 1 - 5.1e-3], rtol=1e-6)


def test_an_empty_drone_is_immobile_stops_colliding_and_keeps_its_penalty():
    """Drone 0 has less than one push left: the push empties it (floored at 0) and still
    moves it; then it moves no more, under its actions or the wind, and its reward stays
    -distance, with no collision term, while it stays active (env-notes section 5)."""
    s = state(FAR, TARGETS, battery=[0.003, 1.0, 1.0], wind=(0.5, 0.0))
    _, s, _, _, info = step(s, [ROLL_RIGHT, HOVER, HOVER])
    assert float(s.battery[0]) == 0.0 and float(s.agent_pos[0, 0]) > -3.0
    np.testing.assert_allclose(s.agent_vel[0], 0.0)
    assert bool(info["active"][0]) and int(info["out_of_battery"]) == 1
    before = np.asarray(s.agent_pos[0])
    crowded = s.replace(agent_pos=s.agent_pos.at[1].set(s.agent_pos[0] + jnp.array([0.05, 0.0])))
    _, after, reward, _, info = step(crowded, [ROLL_RIGHT, HOVER, HOVER])
    np.testing.assert_allclose(after.agent_pos[0], before)
    distance = np.linalg.norm(before - np.asarray(TARGETS[0]))
    np.testing.assert_allclose(reward[0], -distance, rtol=1e-5)
    assert float(info["collisions"]) == 0.0  # drone 1 is 0.05 away, but drone 0 no longer collides


def test_landing_stops_the_drone_and_its_reward():
    """Within landing_radius of its own target a drone lands: velocity 0, inactive, reward
    0 from the next step on, its target held; the episode ends when every drone has landed."""
    near = [[-3.0, 2.9], [0.0, 0.0], [3.0, 3.0]]  # drone 0 is 0.1 from its target
    _, s, reward, done, info = step(state(near, TARGETS), [HOVER] * 3)
    assert bool(s.landed[0]) and not bool(info["active"][0]) and bool(info["active"][1])
    np.testing.assert_allclose(reward[0], -0.1, atol=1e-4)  # the landing step still pays its distance
    assert int(info["targets_reached"]) == 1 and not bool(done)
    moving = PARAMS.replace(target_step=0.3)
    _, s2, reward, _, _ = step(s.replace(wind=jnp.array([0.9, 0.0])), [ROLL_RIGHT] * 3, moving)
    assert float(reward[0]) == 0.0
    np.testing.assert_array_equal(s2.agent_pos[0], s.agent_pos[0])
    np.testing.assert_array_equal(s2.target[0], s.target[0])  # a landed drone's target stays
    assert not np.allclose(s2.target[1:], s.target[1:])  # the others' move
    _, _, _, done, _ = step(state(TARGETS, TARGETS), [HOVER] * 3)
    assert bool(done)


def test_the_collision_penalty_counts_only_airborne_drones():
    """Eq. 5.3: phi = 50 for every other airborne drone closer than d_safe (0.14); a landed
    or empty drone neither collides nor is collided with."""
    close = [[0.0, 0.0], [0.1, 0.0], [3.0, 3.0]]
    targets = [[2.0, 0.0], [2.0, 1.0], [3.0, -3.0]]
    distance = np.linalg.norm(np.asarray(close) - np.asarray(targets), axis=1)
    _, _, reward, _, info = step(state(close, targets), [HOVER] * 3)
    np.testing.assert_allclose(reward[:2], -distance[:2] - 50.0, atol=2e-3)  # moved apart a little by contact
    assert float(info["collisions"]) == 1.0
    for frozen in (state(close, targets, landed=[False, True, False]), state(close, targets, battery=[1.0, 0.0, 1.0])):
        _, _, reward, _, info = step(frozen, [HOVER] * 3)
        assert float(info["collisions"]) == 0.0 and float(reward[0]) > -10.0
    _, _, _, _, info = step(state(close, targets), [HOVER] * 3, PARAMS.replace(d_safe=0.05))
    assert float(info["collisions"]) == 0.0  # d_safe is a parameter


def test_moving_targets_step_within_target_step_inside_the_arena():
    s = state(FAR, [[4.4, 4.4], [0.0, 0.0], [-4.4, 0.0]])
    targets = jax.vmap(lambda k: step(s, [HOVER] * 3, PARAMS.replace(target_step=0.3), k)[1].target)(jnp.arange(500))
    moved = np.asarray(targets) - np.asarray(s.target)
    assert np.abs(moved).max() <= 0.3 + 1e-6 and np.abs(moved[:, 1]).mean() > 0.1  # U(-0.3, 0.3)^2
    assert np.abs(np.asarray(targets)).max() <= 4.5  # clipped to the spawn square
    _, static, _, _, _ = step(s, [HOVER] * 3)
    np.testing.assert_array_equal(static.target, s.target)


def test_the_observation_layout_and_partial_observability():
    """Own velocity, battery, wind (cos, sin, speed), own target; then per other drone its
    relative position, relative velocity, battery and seen flag. Beyond vision_radius the
    five columns are zero and the flag 0, and `visible` says so."""
    s = state(
        [[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]],
        TARGETS,
        vel=[[0.1, 0.2], [0.3, 0.0], [0.0, -0.5]],
        battery=[1.0, 0.5, 0.25],
        wind=(0.0, 0.4),
    )
    full = np.asarray(ENV.observe(s, PARAMS))
    np.testing.assert_allclose(full[0, :8], [0.1, 0.2, 1.0, 0.0, 1.0, 0.4, -3.0, 3.0], atol=1e-6)
    np.testing.assert_allclose(full[0, 8:14], [1.0, 0.0, 0.2, -0.2, 0.5, 1.0], atol=1e-6)
    np.testing.assert_allclose(full[0, 14:20], [3.0, 0.0, -0.1, -0.7, 0.25, 1.0], atol=1e-6)
    partial = PARAMS.replace(vision_radius=1.35)
    obs = np.asarray(ENV.observe(s, partial))
    np.testing.assert_allclose(obs[0, :14], full[0, :14])
    np.testing.assert_allclose(obs[0, 14:20], 0.0)  # drone 2 is 3 away
    np.testing.assert_allclose(obs[2, 8:], 0.0)  # drone 2 sees nobody
    visible = np.asarray(ENV.masks_of(s, partial)["visible"])
    np.testing.assert_array_equal(visible, [[True, True, False], [True, True, False], [False, False, True]])
    assert np.asarray(ENV.masks_of(s, PARAMS)["visible"]).all()


CONDITION_PARAMS = {
    "drones_normal": {},
    "drones_partial": {"vision_radius": 1.35},
    "drones_wind": {"max_wind": 1.0},
    "drones_low_battery": {"initial_battery": 0.2},
    "drones_moving": {"target_step": 0.3},
    "drones_extreme": {"max_wind": 1.0, "initial_battery": 0.2, "vision_radius": 1.35, "target_step": 0.3},
}


def test_the_six_conditions_are_env_notes_table():
    """Table 5.3 as env-notes section 5 corrects it (w_max 0.1 unless strong; b0 1 unless low)."""
    assert {cls.name for cls in CONDITIONS} == set(CONDITION_PARAMS)
    for name, changed in CONDITION_PARAMS.items():
        env = envs.make(name, auto_reset=False)
        assert env.default_params == PARAMS.replace(**changed), name
        assert env.n_agents == 4 and env.obs_dim == 26


N_EPISODES = 64


def test_the_scripted_policy_beats_random_in_every_condition():
    """The six conditions differ only in params, so one program runs them all (a batch of
    6 x 64 environments, each with its condition's params): the scripted policy's return is
    far above random's in each, and it reaches most targets where batteries are full."""
    env = envs.make("drones_normal", auto_reset=False)
    batch = {
        field: np.repeat([PARAMS.replace(**c).__getattribute__(field) for c in CONDITION_PARAMS.values()], N_EPISODES)
        for field in ("max_wind", "initial_battery", "vision_radius", "target_step")
    }
    params = PARAMS.replace(**{field: jnp.asarray(value, jnp.float32) for field, value in batch.items()})
    n = len(CONDITION_PARAMS) * N_EPISODES
    scripted = envs.evaluate(env, jax.random.key(0), "scripted", n, params)
    random = envs.evaluate(env, jax.random.key(0), "random", n, params)
    for k, name in enumerate(CONDITION_PARAMS):
        rows = slice(k * N_EPISODES, (k + 1) * N_EPISODES)
        ours, theirs = scripted["return"][rows], random["return"][rows]
        error = np.sqrt(ours.var() / N_EPISODES + theirs.var() / N_EPISODES)
        assert ours.mean() - theirs.mean() > max(10 * error, 0.5 * abs(theirs.mean())), (name, ours.mean(), theirs.mean())
        if name in ("drones_normal", "drones_partial", "drones_wind", "drones_moving"):
            assert scripted["targets_reached"][rows].mean() > 3.5, name
    low = slice(3 * N_EPISODES, 4 * N_EPISODES)  # drones_low_battery: some run out
    assert scripted["out_of_battery"][low].mean() > 0.5 and random["battery_left"][low].mean() < 0.01


def test_battery_left_is_the_last_step_s():
    """The "last" reduction: hovering for 10 steps leaves 1 - 10 x 1e-4 (the mean over the
    episode would be 0.99945, the maximum 0.9999)."""
    env = envs.make("drones_normal", auto_reset=False, max_steps=10)

    def hover(key, obs, state):
        return jnp.zeros(obs.shape[:2], jnp.int32)

    metrics = envs.evaluate(env, jax.random.key(3), hover, 4)
    np.testing.assert_allclose(metrics["battery_left"], 0.999, rtol=1e-6)


def test_bad_settings_say_what_is_allowed():
    with pytest.raises(ValueError, match="max_wind must be >= 0"):
        envs.make("drones_normal", max_wind=-1.0)
    with pytest.raises(ValueError, match="initial_battery must be > 0"):
        envs.make("drones_low_battery", initial_battery=0.0)
    with pytest.raises(ValueError, match="n_agents must be an integer in 1..32"):
        envs.make("drones_extreme", n_agents=0)
