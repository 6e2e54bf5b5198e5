"""The shared geometry of `envs.core.geometry`: assignments and gathers, in the batch-last layout."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from envs.core import geometry


def optimal_cost(cost: np.ndarray) -> float:
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].sum())


def assignment_cost(cost: np.ndarray, index: np.ndarray) -> float:
    return float(cost[np.arange(len(index)), index].sum())


def random_costs(seed: int, n: int, count: int, ties: bool) -> np.ndarray:
    """`count` square cost matrices `[count, n, n]`: continuous, or small integers (many ties)."""
    rng = np.random.default_rng(seed)
    if ties:
        return rng.integers(0, 3, (count, n, n)).astype(np.float32)
    return rng.uniform(0.0, 2.0, (count, n, n)).astype(np.float32)


#: One compiled matching for every test (each shape compiles once: eager calls would
#: dispatch the algorithm's loops op by op).
hungarian = jax.jit(geometry.hungarian_assignment)


@pytest.mark.parametrize("ties", [False, True])
@pytest.mark.parametrize("n", [1, 2, 3, 5, 8])
def test_hungarian_matches_scipy(n, ties):
    """The total cost is scipy's optimum on every matrix, and every agent gets its own goal
    (the matchings themselves may differ where several are optimal). 50 matrices at once,
    in the environments' batch-last layout `[N, N, 50]`."""
    costs = random_costs(n + 100 * ties, n, 50, ties)  # [50, N, N]
    index = np.asarray(hungarian(jnp.asarray(costs.transpose(1, 2, 0))))  # [N, 50]
    assert index.shape == (n, 50) and index.dtype == np.int32
    for cost, agent_goals in zip(costs, index.T):
        assert sorted(agent_goals) == list(range(n)), agent_goals
        np.testing.assert_allclose(assignment_cost(cost, agent_goals), optimal_cost(cost), rtol=1e-5, atol=1e-5)


def test_hungarian_one_environment_eagerly():
    """Without jit and without batch axes: `[N, N] -> [N]`."""
    cost = random_costs(5, 4, 1, ties=False)[0]
    index = np.asarray(geometry.hungarian_assignment(jnp.asarray(cost)))
    assert index.shape == (4,) and sorted(index) == [0, 1, 2, 3]
    np.testing.assert_allclose(assignment_cost(cost, index), optimal_cost(cost), rtol=1e-6)


def test_hungarian_all_ties():
    """A constant matrix: every permutation is optimal; the result must still be one."""
    index = np.asarray(hungarian(jnp.ones((6, 6))))
    assert sorted(index) == list(range(6))


def test_hungarian_more_goals_than_agents():
    cost = np.random.default_rng(7).uniform(size=(3, 5)).astype(np.float32)
    index = np.asarray(hungarian(jnp.asarray(cost)))
    assert len(set(index)) == 3 and index.max() < 5
    np.testing.assert_allclose(assignment_cost(cost, index), optimal_cost(cost), rtol=1e-6)


@pytest.mark.parametrize("ties", [False, True])
def test_hungarian_batch_last_jit_and_vmap(ties):
    """Batch-last `[N, N, *B]` (the environments' layout), under jit, and under jax.vmap over a
    leading axis, all give the optimal cost of each environment's own matrix."""
    n = 8
    costs = random_costs(3 + ties, n, 12, ties)  # [12, N, N]
    expected = np.array([optimal_cost(c) for c in costs])

    def total(index):  # index [12, N] per matrix of `costs`
        return np.array([assignment_cost(c, i) for c, i in zip(costs, np.asarray(index))])

    batch_last = jnp.asarray(costs.transpose(1, 2, 0).reshape(n, n, 3, 4))  # [N, N, 3, 4]
    index = hungarian(batch_last)
    assert index.shape == (n, 3, 4)
    np.testing.assert_allclose(total(np.asarray(index).reshape(n, 12).T), expected, rtol=1e-5, atol=1e-5)

    index = jax.jit(jax.vmap(geometry.hungarian_assignment))(jnp.asarray(costs))
    assert index.shape == (12, n)
    np.testing.assert_allclose(total(index), expected, rtol=1e-5, atol=1e-5)
    assert all(sorted(row) == list(range(n)) for row in np.asarray(index))


def test_greedy_assignment_takes_the_nearest_free_point_in_index_order():
    rng = np.random.default_rng(0)
    dist = rng.uniform(size=(4, 6, 5)).astype(np.float32)  # [N, G, B]
    index = np.asarray(geometry.greedy_assignment(jnp.asarray(dist)))
    assert index.shape == (4, 5)
    for b in range(5):
        free = list(range(6))
        for i in range(4):
            pick = min(free, key=lambda g, i=i, b=b: dist[i, g, b])
            assert index[i, b] == pick
            free.remove(pick)
    # The greedy choice is not optimal in general: agent 0 takes the point agent 1 needs.
    dist = jnp.array([[0.0, 0.1], [0.0, 9.0]])
    assert np.asarray(geometry.greedy_assignment(dist)).tolist() == [0, 1]
    assert np.asarray(hungarian(dist)).tolist() == [1, 0]


def test_gathers():
    rng = np.random.default_rng(1)
    points = rng.normal(size=(5, 2, 3)).astype(np.float32)  # [G, 2, B]
    dist = rng.uniform(size=(4, 5, 3)).astype(np.float32)  # [N, G, B]
    index = rng.integers(0, 5, (4, 3)).astype(np.int32)  # [N, B]
    gathered = np.asarray(geometry.gather_points(jnp.asarray(points), jnp.asarray(index)))
    chosen = np.asarray(geometry.gather_dist(jnp.asarray(dist), jnp.asarray(index)))
    for i in range(4):
        for b in range(3):
            np.testing.assert_array_equal(gathered[i, :, b], points[index[i, b], :, b])
            assert chosen[i, b] == dist[i, index[i, b], b]


def test_unit():
    v = jnp.array([[3.0, 4.0], [0.0, 0.0], [0.0, -2.0]])
    np.testing.assert_allclose(np.asarray(geometry.unit(v)), [[0.6, 0.8], [0.0, 0.0], [0.0, -1.0]], rtol=1e-6)
