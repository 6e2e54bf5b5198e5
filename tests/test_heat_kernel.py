"""CDC's heat kernel (eq. 4.3-4.5, 4.9) pinned to scipy.linalg.expm and to a plain loop."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

from marljax.algorithms import heat_kernel as hk

METHODS = hk.METHODS


def jitted(fn, static_argnums):
    """`fn` jitted once per shape and route: eagerly, each of the written-out products' small
    operations is dispatched, and compiled, on its own (2 to 3 times slower here). "expm" stays
    eager: its jitted program (every Pade branch) compiles slower than it runs."""
    compiled = jax.jit(fn, static_argnums=static_argnums)
    return lambda *args: (fn if args[4:] == ("expm",) else compiled)(*args)


stable_heat_kernel = jitted(hk.stable_heat_kernel, (1, 2, 3, 4))
critical_index = jitted(hk.critical_index, (1, 2, 3, 4))
heat_kernel_grid = jax.jit(hk.heat_kernel_grid, static_argnums=(1, 2, 3))


def random_weights(rng: np.random.Generator, n: int, symmetric: bool = True) -> np.ndarray:
    """Sigmoid edge weights, as eq. 4.2 makes them."""
    logits = rng.uniform(-4, 4, (n, n))
    if symmetric:
        logits = (logits + logits.T) / 2
    return 1 / (1 + np.exp(-logits))


def reference_laplacian(weights: np.ndarray) -> np.ndarray:
    degree = weights.sum(-1)
    scale = np.diag(degree**-0.5)
    return scale @ (np.diag(degree) - weights) @ scale


def reference_stable(weights, grid_step, grid_points, threshold):
    """Eq. 4.5 as a plain loop over scipy's expm at every grid point: (H*, k^)."""
    laplacian = reference_laplacian(weights)
    grid = [scipy.linalg.expm(-grid_step * k * laplacian) for k in range(1, grid_points + 1)]
    n = len(weights)
    value, index = np.zeros((n, n)), np.zeros((n, n), int)
    for u in range(n):
        for v in range(n):
            for k in range(grid_points - 1):
                h, h_next = grid[k][u, v], grid[k + 1][u, v]
                if abs(h) > 0 and abs(h_next - h) / abs(h) < threshold:
                    value[u, v], index[u, v] = h, k + 1
                    break
    return value, index


def test_laplacian_and_the_grid_against_scipy_expm():
    rng = np.random.default_rng(0)
    with jax.enable_x64(True):
        for n in (2, 4, 7):
            weights = random_weights(rng, n)
            laplacian = np.asarray(hk.normalised_laplacian(jnp.asarray(weights)))
            np.testing.assert_allclose(laplacian, reference_laplacian(weights), atol=1e-14)
            grid = np.asarray(heat_kernel_grid(jnp.asarray(laplacian), 0.05, 40))
            for k in (1, 7, 40):
                np.testing.assert_allclose(grid[k - 1], scipy.linalg.expm(-0.05 * k * laplacian), atol=1e-12)


# "expm" shares everything but its step kernel with "taylor": its slower cases run in make test-slow.
SLOW_EXPM = pytest.param("expm", marks=pytest.mark.slow)
# Each route and each grid step once in make test; the other pairs in make test-slow.
PLAIN_LOOP_CASES = [("taylor", 0.05), ("eigh", 1.0)]
PLAIN_LOOP_CASES += [pytest.param(m, step, marks=pytest.mark.slow) for m, step in (("taylor", 1.0), ("eigh", 0.05))]
PLAIN_LOOP_CASES += [pytest.param("expm", step, marks=pytest.mark.slow) for step in (0.05, 1.0)]


@pytest.mark.parametrize("method, grid_step", PLAIN_LOOP_CASES)
def test_stable_kernel_matches_a_plain_loop_over_scipy(method, grid_step):
    rng = np.random.default_rng(1)
    with jax.enable_x64(True):
        for n in (3, 4, 6, 10):
            weights = random_weights(rng, n)
            expected, expected_index = reference_stable(weights, grid_step, 300, 0.05)
            laplacian = hk.normalised_laplacian(jnp.asarray(weights))
            index, stable = critical_index(laplacian, grid_step, 300, 0.05, method)
            np.testing.assert_array_equal(np.asarray(index), expected_index)
            assert bool(jnp.all(stable))  # dense sigmoid graphs always settle (comm-methods.md 1.3)
            value = stable_heat_kernel(jnp.asarray(weights), grid_step, 300, 0.05, method)
            np.testing.assert_allclose(np.asarray(value), expected, atol=1e-12)


def test_directed_graphs_through_expm():
    rng = np.random.default_rng(2)
    with jax.enable_x64(True):
        weights = random_weights(rng, 5, symmetric=False)
        expected, _ = reference_stable(weights, 0.05, 300, 0.05)
        value = stable_heat_kernel(jnp.asarray(weights), 0.05, 300, 0.05, "expm")
        np.testing.assert_allclose(np.asarray(value), expected, atol=1e-12)


def test_eigen_form_of_eq_4_4_and_the_factored_grid_equal_expm():
    rng = np.random.default_rng(3)
    with jax.enable_x64(True):
        weights = random_weights(rng, 6)
        laplacian = jnp.asarray(reference_laplacian(weights))
        index = jnp.asarray(rng.integers(1, 301, (6, 6))).at[0, 1].set(1).at[2, 3].set(300).at[4, 4].set(18)
        eigenvalues, vectors = np.linalg.eigh(np.asarray(laplacian))
        for k in (1, 13, 299):
            eq_4_4 = (vectors * np.exp(-eigenvalues * 0.05 * k)) @ vectors.T
            np.testing.assert_allclose(eq_4_4, scipy.linalg.expm(-0.05 * k * np.asarray(laplacian)), atol=1e-12)
        factors = hk.grid_factors(hk.step_kernel(laplacian, 0.05, "taylor"), 300)
        powers = np.asarray(hk.kernel_at(*factors, index))
        for u in range(6):
            for v in range(6):  # every pair at its own k, the grid's ends and a block's edge among them
                k = int(index[u, v])
                assert powers[u, v] == pytest.approx(scipy.linalg.expm(-0.05 * k * np.asarray(laplacian))[u, v], abs=1e-12)


@pytest.mark.parametrize("method", METHODS)
def test_no_stable_value_gives_zero(method):
    with jax.enable_x64(True):
        # A grid too short for the off-diagonal entries to settle: they rise by over 5% a step.
        weights = jnp.asarray(random_weights(np.random.default_rng(4), 4))
        index, stable = critical_index(hk.normalised_laplacian(weights), 0.05, 5, 0.05, method)
        value = stable_heat_kernel(weights, 0.05, 5, 0.05, method)
        assert bool(jnp.all(jnp.diagonal(stable))) and not bool(jnp.any(stable & ~jnp.eye(4, dtype=bool)))
        np.testing.assert_array_equal(np.asarray(value)[~np.eye(4, dtype=bool)], 0.0)
        # An isolated node (an inactive agent: all of its weights zero) exchanges nothing.
        isolated = weights.at[2, :].set(0.0).at[:, 2].set(0.0)
        value = np.asarray(stable_heat_kernel(isolated, 0.05, 300, 0.05, method))
        assert np.all(value[2, [0, 1, 3]] == 0) and np.all(value[[0, 1, 3], 2] == 0)
        assert np.all(np.isfinite(value))


def loss_of(weights, method):
    return jnp.sum(jnp.sin(3.0 * stable_heat_kernel(weights, 0.05, 300, 0.05, method)))


@pytest.mark.parametrize("method", ["taylor", "eigh", SLOW_EXPM])
def test_gradients_equal_finite_differences(method):
    rng = np.random.default_rng(5)
    with jax.enable_x64(True):
        graphs = [random_weights(rng, 4), random_weights(rng, 7), np.full((4, 4), 0.5)]  # the last one degenerate
        for weights in graphs:
            weights = jnp.asarray(weights)
            grad = jax.grad(loss_of)(weights, method)
            assert bool(jnp.all(jnp.isfinite(grad)))
            for _ in range(3):
                direction = rng.normal(size=weights.shape)
                direction = jnp.asarray((direction + direction.T) / 2)
                eps = 1e-6
                numeric = (loss_of(weights + eps * direction, method) - loss_of(weights - eps * direction, method)) / (2 * eps)
                assert float(jnp.sum(grad * direction)) == pytest.approx(float(numeric), rel=1e-5, abs=1e-8)


def test_both_methods_agree_in_float32_and_under_vmap():
    """The powers route against the eigen-form (their derivatives are different formulas)."""
    weights = jnp.asarray(np.stack([random_weights(np.random.default_rng(6 + i), 5) for i in range(8)]), jnp.float32)
    methods = ("taylor", "eigh")
    values = [jax.jit(jax.vmap(lambda w, m=m: hk.stable_heat_kernel(w, 0.05, 300, 0.05, m)))(weights) for m in methods]
    np.testing.assert_allclose(values[0], values[1], atol=2e-5)
    grads = [jax.grad(lambda w, m=m: jnp.sum(jnp.sin(3.0 * stable_heat_kernel(w, 0.05, 300, 0.05, m))))(weights) for m in methods]
    np.testing.assert_allclose(grads[0], grads[1], rtol=1e-3, atol=1e-4)


def two_communities() -> np.ndarray:
    """Figure 4.2's kind of graph: two communities of four (weights 0.4 to 0.9), each with a
    node (0, 5) tied to it by one edge of 0.35, and the weak bridge 0-5 of weight 0.3."""
    weights = np.zeros((10, 10))
    for group in ([1, 2, 3, 4], [6, 7, 8, 9]):
        pairs = [(i, j) for i in group for j in group if i < j]
        for (i, j), w in zip(pairs, [0.9, 0.8, 0.7, 0.6, 0.5, 0.4]):
            weights[i, j] = weights[j, i] = w
    for i, j, w in [(0, 1, 0.35), (5, 6, 0.35), (0, 5, 0.3)]:
        weights[i, j] = weights[j, i] = w
    return weights


def test_figure_4_2_the_heat_kernel_keeps_the_bridge_that_thresholding_loses():
    """Keeping the edges above the 40th weight percentile loses the bridge; keeping as many
    edges, those of the largest H*, keeps it. It holds on the fine grid (dp = 0.05) and only
    where the bridge's ends are weakly tied to their communities: H* scales roughly as
    s_uv / sqrt(d_u d_v). Measured on random graphs of this family, the fine grid keeps the
    bridge in 68% of them and the integer grid (dp = 1) in none; a bridge between two
    members of dense cliques is ranked last by H* on either grid (see the CDC README)."""
    weights = two_communities()
    edges = [(i, j) for i in range(10) for j in range(i + 1, 10) if weights[i, j] > 0]
    w = np.array([weights[e] for e in edges])
    above_percentile = w > np.percentile(w, 40)
    bridge = edges.index((0, 5))
    assert not above_percentile[bridge]
    kept = int(above_percentile.sum())
    for grid_step, keeps_bridge in ((0.05, True), (1.0, False)):
        heat = np.asarray(stable_heat_kernel(jnp.asarray(weights, jnp.float32), grid_step, 300, 0.05))
        by_heat = np.argsort(-np.array([heat[e] for e in edges]))[:kept]
        assert (bridge in by_heat) == keeps_bridge, grid_step


def test_the_weights_ignore_the_edges_scale_and_pin_the_self_weight_on_the_fine_grid():
    """What chapter 4's heat-kernel-weights measures: L^ = I - D^-1/2 S D^-1/2 is the same for
    c S, so H* is too, whatever the edges' overall level; and on the fine grid an agent's own
    weight H*_uu is taken at the first grid point, 1 - 0.05 L^_uu + O(0.05^2), in (0.95, 1),
    wherever the self-edge is more than about a twentieth of its degree."""
    rng = np.random.default_rng(3)
    weights = np.stack([random_weights(rng, 4) for _ in range(16)])
    heat = np.asarray(stable_heat_kernel(jnp.asarray(weights, jnp.float32), 0.05, 300, 0.05, "taylor"))
    for scale in (1e-3, 0.25):
        scaled = stable_heat_kernel(jnp.asarray(scale * weights, jnp.float32), 0.05, 300, 0.05, "taylor")
        np.testing.assert_allclose(scaled, heat, atol=2e-5)
    diagonal = np.diagonal(heat, axis1=-2, axis2=-1)
    self_share = np.diagonal(weights, axis1=-2, axis2=-1) / weights.sum(-1)
    tied = self_share > 0.06  # the others: a later critical time, a smaller self-weight
    assert tied.sum() >= 32  # most of the 64 agents
    np.testing.assert_allclose(diagonal[tied], 1 - 0.05 * (1 - self_share[tied]), atol=2e-3)
    assert np.all((diagonal[tied] > 0.95) & (diagonal[tied] < 1))


def test_an_unknown_route_is_refused():
    for call in (
        lambda: hk.stable_heat_kernel(jnp.ones((3, 3)), 0.05, 10, 0.05, "pade"),
        lambda: hk.heat_kernel_grid(jnp.eye(3), 0.05, 10, "pade"),
    ):
        with pytest.raises(ValueError, match="allowed: 'taylor', 'expm', 'eigh'"):
            call()
