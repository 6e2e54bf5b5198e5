"""The heat kernel of CDC's communication graph (thesis section 4.2.3, eq. 4.3-4.5 and 4.9).

Given edge weights S `[..., N, N]` (eq. 4.2), the degree matrix D = diag(sum_v s_uv), the
Laplacian L = D - S and its normalised form L^ = D^-1/2 L D^-1/2 define the heat
diffusion dH/dp = -L^ H (eq. 4.3), whose solution is the heat kernel H(p) = expm(-p L^)
(eq. 4.9; eq. 4.4 is its eigen-form, sum_i exp(-lambda_i p) phi_i phi_i^T). CDC reads it on
a uniform grid p_k = k dp, k = 1..P, and for every pair (u, v) takes the critical time
p^(u, v) at which the heat transfer has become stable (eq. 4.5),

    |H(p_{k+1})_uv - H(p_k)_uv| / |H(p_k)_uv| < delta,

the first such grid point (k = 1..P-1: both points on the grid); H*_uv = H(p^(u, v))_uv,
and H*_uv = 0 where no grid point is stable (the pair does not communicate).

Three routes, equal in value (each pinned to `scipy.linalg.expm` in tests/test_heat_kernel.py):
- **"taylor"** (CDC's default) and **"expm"**: on a uniform grid H(p_k) = E^k with
  E = H(dp) = expm(-dp L^), so one step kernel gives the whole grid by multiplication
  (doubling: log2 P batched products). E is `jax.scipy.linalg.expm` ("expm", which takes
  directed graphs too) or a Taylor series of fixed order after a fixed scaling, exact to
  float precision because a symmetric graph's L^ has its eigenvalues in [0, 2]
  (`step_kernel`). The value at each pair's own k^ is recomputed by binary powers (E, E^2,
  E^4, ... then one matrix-vector product per set bit of k^, `kernel_at`), so that its
  gradient runs through E and products only.
- **"eigh"**: one `eigh` of the symmetric L^ gives the grid by eq. 4.4 and the values at k^;
  their derivative is the Daleckii-Krein formula (`spectral_stable_kernel`), continuous
  through repeated eigenvalues (autodiff through `eigh` would divide by eigenvalue gaps,
  which vanish on symmetric configurations such as equal distances between agents).
The critical times are piecewise constant in the weights: the search carries no gradient,
only H at p^ does (to the edge weights, hence to eq. 4.1-4.2's networks).

Why "taylor" is the default: inside a training loop with minibatches of 1,024 graphs, XLA's
CPU runtime (jaxlib 0.10.2) wedged on this project's 2-core machine, every worker of its
thread pool waiting and the program never finishing, when the program held LAPACK's `eigh`
(and, earlier, a `lax.while_loop` that stopped the search once every pair had found its
point: hence the whole grid is read at once, `first_stable`). It was reproduced three
times with "eigh" and never with "taylor" or "expm"; `--xla_cpu_multi_thread_eigen=false`
did not prevent it. "taylor" has no custom call and no run-time branch, and is faster than
`jax.scipy.linalg.expm`, whose batched form evaluates every Pade branch and 16 conditional
squarings per matrix (timed by benchmarks/cdc_throughput.py: at B = 1,024, N = 4 one batched
`expm` took 47-65 ms here, 180 ms with its gradient, measured while other jobs ran).

Degrees are floored at `DEGREE_FLOOR` before D^-1/2, so that an isolated node (an inactive
agent, all of its weights zero) gives a zero row of L^ rather than a division by zero. Its
entries H_uv are 0 for u != v at every p, never stable, so H*_uv = 0.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
from jax.scipy.linalg import expm

DEGREE_FLOOR = 1e-6
METHODS = ("taylor", "expm", "eigh")
TAYLOR_ORDER, TAYLOR_NORM = 12, 0.25  # the series' terms, and the norm it is summed at (scaling and squaring)


def normalised_laplacian(weights: jax.Array) -> jax.Array:
    """L^ = D^-1/2 (D - S) D^-1/2 of edge weights S `[..., N, N]`, D = diag(sum_v s_uv)."""
    degree = jnp.sum(weights, axis=-1)
    laplacian = degree[..., :, None] * jnp.eye(weights.shape[-1], dtype=weights.dtype) - weights
    inv_sqrt = jax.lax.rsqrt(jnp.maximum(degree, DEGREE_FLOOR))
    return inv_sqrt[..., :, None] * laplacian * inv_sqrt[..., None, :]


def step_kernel(laplacian: jax.Array, grid_step: float, method: str = "expm") -> jax.Array:
    """E = H(dp) = expm(-dp L^) (eq. 4.9 at the grid step), `[..., N, N]`: "expm",
    `jax.scipy.linalg.expm` (Pade, its scaling chosen from the matrix at run time); "taylor",
    the series to order 12 after a scaling fixed in advance, which the normalised Laplacian of
    a symmetric graph allows (its eigenvalues lie in [0, 2], so ||dp L^|| <= 2 dp): the
    remainder is below 1e-17 of the norm, and the whole is a fixed chain of matrix products,
    without the run-time branches and custom calls of `expm`."""
    if method == "expm":
        return expm(-grid_step * laplacian)
    squarings = max(0, math.ceil(math.log2(2.0 * grid_step / TAYLOR_NORM)))
    scaled = -grid_step / 2**squarings * laplacian
    eye = jnp.eye(laplacian.shape[-1], dtype=laplacian.dtype)
    kernel = eye
    for k in range(TAYLOR_ORDER, 0, -1):  # Horner: I + A (I + A/2 (... (I + A/m)))
        kernel = eye + (scaled @ kernel) / k
    for _ in range(squarings):
        kernel = kernel @ kernel
    return kernel


def _powers(kernel: jax.Array, count: int) -> jax.Array:
    """E^1..E^count `[..., count, N, N]` by doubling: log2(count) batched products, no loop."""
    powers = kernel[..., None, :, :]
    while powers.shape[-3] < count:
        powers = jnp.concatenate([powers, powers[..., -1:, :, :] @ powers], axis=-3)
    return powers[..., :count, :, :]


def spectral_grid(eigenvalues: jax.Array, vectors: jax.Array, grid_step: float, grid_points: int) -> jax.Array:
    """Eq. 4.4 on the grid: H(p_k) = sum_i exp(-lambda_i p_k) phi_i phi_i^T, k = 1..P,
    `[..., P, N, N]`, from a symmetric Laplacian's `eigh`."""
    times = grid_step * jnp.arange(1, grid_points + 1, dtype=eigenvalues.dtype)
    decay = jnp.exp(-times[:, None] * eigenvalues[..., None, :])  # [..., P, i]
    return jnp.einsum("...ki,...ui,...vi->...kuv", decay, vectors, vectors)


def heat_kernel_grid(laplacian: jax.Array, grid_step: float, grid_points: int, method: str = "expm") -> jax.Array:
    """H(p_k) for k = 1..P `[..., P, N, N]` by any route."""
    if method in ("taylor", "expm"):
        return _powers(step_kernel(laplacian, grid_step, method), grid_points)
    if method == "eigh":
        return spectral_grid(*jnp.linalg.eigh(laplacian), grid_step, grid_points)
    raise ValueError(f"unknown heat kernel method {method!r}; allowed: {', '.join(map(repr, METHODS))}")


# --- eq. 4.5: the critical times ---------------------------------------------------------------
def relative_change(h: jax.Array, h_next: jax.Array) -> jax.Array:
    """Eq. 4.5's |H(p_{k+1}) - H(p_k)| / |H(p_k)|, infinite where H(p_k) = 0 (never stable)."""
    magnitude = jnp.abs(h)
    return jnp.where(magnitude > 0, jnp.abs(h_next - h) / jnp.where(magnitude > 0, magnitude, 1.0), jnp.inf)


def first_stable(grid: jax.Array, threshold: float) -> tuple[jax.Array, jax.Array]:
    """Eq. 4.5 on H(p_1..p_P) `[..., P, N, N]`: (k^ `[..., N, N]` int32, the first grid index
    whose relative change to the next point is below `threshold`; `stable`, whether any is).
    One reduction over the grid (a sentinel that always passes marks "none"), so that XLA
    fuses the grid into it instead of computing it once per reduction."""
    passes = relative_change(grid[..., :-1, :, :], grid[..., 1:, :, :]) < threshold
    sentinel = jnp.ones_like(passes[..., :1, :, :])
    first = jnp.argmax(jnp.concatenate([passes, sentinel], axis=-3), axis=-3).astype(jnp.int32)
    return first + 1, first < passes.shape[-3]


def critical_index(
    laplacian: jax.Array, grid_step: float, grid_points: int, threshold: float, method: str = "taylor"
) -> tuple[jax.Array, jax.Array]:
    """Eq. 4.5's search, without gradient: (k^ `[..., N, N]`, the grid index of p^; `stable`)."""
    grid = heat_kernel_grid(jax.lax.stop_gradient(laplacian), grid_step, grid_points, method)
    return first_stable(grid, threshold)


# --- H* with its gradient: the eigen-form (symmetric graphs) ----------------------------------
def _divided_differences(eigenvalues: jax.Array, time: jax.Array) -> jax.Array:
    """F_ij = (e^{-p l_i} - e^{-p l_j}) / (l_i - l_j), and -p e^{-p l_i} where l_i = l_j:
    `eigenvalues [..., N]`, `time [...]` -> `[..., N, N]`, written as -p e^{-p l_j}
    (e^x - 1) / x with x = -p (l_i - l_j), which is smooth through x = 0."""
    p = time[..., None, None]
    x = -p * (eigenvalues[..., :, None] - eigenvalues[..., None, :])
    small = jnp.abs(x) < 1e-4
    phi = jnp.where(small, 1.0 + x / 2.0, jnp.expm1(x) / jnp.where(small, 1.0, x))
    return -p * jnp.exp(-p * eigenvalues[..., None, :]) * phi


def _spectral_parts(laplacian, grid_step, grid_points, threshold):
    eigenvalues, vectors = jnp.linalg.eigh(laplacian)
    index, stable = first_stable(spectral_grid(eigenvalues, vectors, grid_step, grid_points), threshold)
    times = grid_step * index.astype(laplacian.dtype)
    decay = jnp.exp(-times[..., None] * eigenvalues[..., None, None, :])  # [..., u, v, i]
    value = jnp.einsum("...uvi,...ui,...vi->...uv", decay, vectors, vectors)  # eq. 4.4 at p^(u, v)
    return jnp.where(stable, value, 0.0), (eigenvalues, vectors, times, stable)


@functools.partial(jax.custom_jvp, nondiff_argnums=(1, 2, 3))
def spectral_stable_kernel(laplacian: jax.Array, grid_step: float, grid_points: int, threshold: float) -> jax.Array:
    """H* of a symmetric normalised Laplacian `[..., N, N]` from one `eigh`: the search and
    H(p^)_uv = sum_i exp(-lambda_i p^_uv) phi_i(u) phi_i(v) (eq. 4.4). Its derivative is the
    Daleckii-Krein formula dH(p) = Phi (F(p) o (Phi^T dL Phi)) Phi^T, F the divided
    differences of exp(-p .), continuous through repeated eigenvalues (autodiff through
    `eigh` would divide by their gaps)."""
    return _spectral_parts(laplacian, grid_step, grid_points, threshold)[0]


@spectral_stable_kernel.defjvp
def _spectral_stable_kernel_jvp(grid_step, grid_points, threshold, primals, tangents):
    (laplacian,), (d_laplacian,) = primals, tangents
    value, (eigenvalues, vectors, times, stable) = _spectral_parts(laplacian, grid_step, grid_points, threshold)
    rotated = jnp.einsum("...ai,...ab,...bj->...ij", vectors, d_laplacian, vectors)  # Phi^T dL Phi
    differences = _divided_differences(eigenvalues[..., None, None, :], times)  # [..., u, v, i, j]
    weighted = differences * rotated[..., None, None, :, :]  # [..., u, v, i, j]
    tangent = jnp.einsum("...vj,...uvj->...uv", vectors, jnp.einsum("...ui,...uvij->...uvj", vectors, weighted))
    return value, jnp.where(stable, tangent, 0.0)


# --- H* with its gradient: powers of one expm (any graph) -------------------------------------
def kernel_at(laplacian: jax.Array, index: jax.Array, grid_step: float, grid_points: int, method: str = "expm") -> jax.Array:
    """H(p_k)_uv = (E^k)_uv for each pair's own grid index k = `index[..., u, v]` (in 0..P),
    `[..., N, N]`: binary powers of E = expm(-dp L^), so that the gradient runs through
    `expm` and matrix products only."""
    n = laplacian.shape[-1]
    squares = [step_kernel(laplacian, grid_step, method)]  # E^(2^b)
    for _ in range(max(math.ceil(math.log2(grid_points + 1)), 1) - 1):
        squares.append(squares[-1] @ squares[-1])
    # One vector per pair: column v of E^k is E^k e_v, and its row u the entry.
    vectors = jnp.broadcast_to(jnp.eye(n, dtype=laplacian.dtype), index.shape + (n,))  # [..., u, v, :] = e_v
    for bit, square in enumerate(squares):
        moved = jnp.einsum("...ij,...uvj->...uvi", square, vectors)
        vectors = jnp.where(((index >> bit) & 1)[..., None] == 1, moved, vectors)
    return jnp.einsum("...uvu->...uv", vectors)


def stable_heat_kernel(
    weights: jax.Array, grid_step: float, grid_points: int, threshold: float, method: str = "taylor"
) -> jax.Array:
    """Eq. 4.5: H*_uv = H(p^(u, v))_uv where a grid point is stable, else 0; `[..., N, N]`
    from edge weights S `[..., N, N]` (eq. 4.2), differentiable in S. "taylor" and "eigh" need
    a symmetric S; "expm" (one `jax.scipy.linalg.expm`, then products) takes any."""
    laplacian = normalised_laplacian(weights)
    if method == "eigh":
        return spectral_stable_kernel(laplacian, grid_step, grid_points, threshold)
    index, stable = critical_index(laplacian, grid_step, grid_points, threshold, method)
    return jnp.where(stable, kernel_at(laplacian, index, grid_step, grid_points, method), 0.0)
