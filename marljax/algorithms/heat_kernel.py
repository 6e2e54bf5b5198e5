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
  E = H(dp) = expm(-dp L^), so one step kernel gives the whole grid by multiplication. E is
  `jax.scipy.linalg.expm` ("expm", which takes directed graphs too) or a Taylor series of
  fixed order after a fixed scaling, exact to float precision because a symmetric graph's
  L^ has its eigenvalues in [0, 2] (`step_kernel`). The grid is never stored: with
  b = ceil(sqrt(P)), E^k = E^(b j) E^(i+1) for k = b j + i + 1 (`grid_factors`: two stacks
  of about sqrt(P) powers each), and the search's reduction reads H(p_k) and H(p_{k+1}) as
  products of the two, which XLA fuses into it (`first_stable`). The value at each pair's
  own k^ is one row of E^(b j) times one column of E^(i+1) (`kernel_at`), so its gradient
  runs through two gathers and the factors' products only.
- **"eigh"**: one `eigh` of the symmetric L^ gives the grid by eq. 4.4 and the values at k^;
  their derivative is the Daleckii-Krein formula (`spectral_stable_kernel`), continuous
  through repeated eigenvalues (autodiff through `eigh` would divide by eigenvalue gaps,
  which vanish on symmetric configurations such as equal distances between agents).
The critical times are piecewise constant in the weights: the search carries no gradient,
only H at p^ does (to the edge weights, hence to eq. 4.1-4.2's networks). The matrices are
N x N for N agents, and their products are written out as multiply-adds (`matmul`).

Why "taylor" is the default: inside a training loop with minibatches of 1,024 graphs, XLA's
CPU runtime (jaxlib 0.10.2) wedged on this project's 2-core machine, every worker of its
thread pool waiting and the program never finishing, when the program held LAPACK's `eigh`
(and, earlier, a `lax.while_loop` that stopped the search once every pair had found its
point: hence the search reads the whole grid in one reduction). It was reproduced three
times with "eigh" and never with "taylor" or "expm"; `--xla_cpu_multi_thread_eigen=false`
did not prevent it. "taylor" has no custom call and no run-time branch, and is faster than
`jax.scipy.linalg.expm`, whose batched form evaluates every Pade branch and 16 conditional
squarings per matrix. benchmarks/results/cdc.md times the routes.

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
TAYLOR_NORM = 0.25  # the largest norm at which the series is summed (scaling and squaring above it)
UNROLLED_UP_TO = 16  # matrix products of up to this many agents are written out (`matmul`)


def matmul(a: jax.Array, b: jax.Array) -> jax.Array:
    """a @ b for stacks of small matrices `[..., N, K] @ [..., K, M]` (leading axes broadcast),
    written as K broadcast multiply-adds. XLA's CPU dot is slow on large batches of tiny
    matrices: 1,024 products of 4 x 4 took 3 ms here, against 0.04 ms written out, which XLA
    also fuses into the search's reduction (`first_stable`). The gradient is two more such
    products (`_matmul_vjp`); autodiff of the written-out form would be N slices and pads.
    Matrices larger than `UNROLLED_UP_TO` go to the dot."""
    if a.shape[-1] > UNROLLED_UP_TO:
        return a @ b
    return _unrolled_matmul(a, b)


def _multiply_adds(a: jax.Array, b: jax.Array) -> jax.Array:
    product = a[..., :, 0, None] * b[..., None, 0, :]
    for j in range(1, a.shape[-1]):
        product = product + a[..., :, j, None] * b[..., None, j, :]
    return product


def _sum_to(x: jax.Array, shape: tuple[int, ...]) -> jax.Array:
    """x summed over the axes along which an operand of `shape` was broadcast."""
    x = jnp.sum(x, axis=tuple(range(x.ndim - len(shape))))
    return jnp.sum(x, axis=tuple(i for i, size in enumerate(shape) if size == 1 and x.shape[i] != 1), keepdims=True)


@jax.custom_vjp
def _unrolled_matmul(a: jax.Array, b: jax.Array) -> jax.Array:
    return _multiply_adds(a, b)


def _matmul_forward(a, b):
    return _multiply_adds(a, b), (a, b)


def _matmul_vjp(residuals, cotangent):
    a, b = residuals
    da = _multiply_adds(cotangent, jnp.swapaxes(b, -1, -2))  # dL/da = g b^T
    db = _multiply_adds(jnp.swapaxes(a, -1, -2), cotangent)  # dL/db = a^T g
    return _sum_to(da, a.shape), _sum_to(db, b.shape)


_unrolled_matmul.defvjp(_matmul_forward, _matmul_vjp)


def normalised_laplacian(weights: jax.Array) -> jax.Array:
    """L^ = D^-1/2 (D - S) D^-1/2 of edge weights S `[..., N, N]`, D = diag(sum_v s_uv)."""
    degree = jnp.sum(weights, axis=-1)
    laplacian = degree[..., :, None] * jnp.eye(weights.shape[-1], dtype=weights.dtype) - weights
    inv_sqrt = jax.lax.rsqrt(jnp.maximum(degree, DEGREE_FLOOR))
    return inv_sqrt[..., :, None] * laplacian * inv_sqrt[..., None, :]


def taylor_order(norm: float, dtype) -> int:
    """The fewest terms m of the exponential's series at a matrix of norm <= `norm` whose
    remainder bound norm^(m+1) / (m+1)! is below the dtype's resolution (float32: 5 terms at
    norm 0.1, float64: 9)."""
    order, term = 0, 1.0
    while term * norm / (order + 1) >= float(jnp.finfo(dtype).eps) / 2:
        order, term = order + 1, term * norm / (order + 1)
    return max(order, 1)


def step_kernel(laplacian: jax.Array, grid_step: float, method: str = "expm") -> jax.Array:
    """E = H(dp) = expm(-dp L^) (eq. 4.9 at the grid step), `[..., N, N]`: "expm",
    `jax.scipy.linalg.expm` (Pade, its scaling chosen from the matrix at run time); "taylor",
    the series after a scaling fixed in advance, which the normalised Laplacian of a symmetric
    graph allows (its eigenvalues lie in [0, 2], so ||dp L^|| <= 2 dp), to the order at which
    the remainder is below the dtype's resolution (`taylor_order`): a fixed chain of matrix
    products, without the run-time branches and custom calls of `expm`."""
    if method == "expm":
        return expm(-grid_step * laplacian)
    if method != "taylor":
        raise ValueError(f"unknown heat kernel method {method!r}; allowed: {', '.join(map(repr, METHODS))}")
    squarings = max(0, math.ceil(math.log2(2.0 * grid_step / TAYLOR_NORM)))
    scaled = -grid_step / 2**squarings * laplacian
    eye = jnp.eye(laplacian.shape[-1], dtype=laplacian.dtype)
    kernel = eye
    for k in range(taylor_order(2.0 * grid_step / 2**squarings, laplacian.dtype), 0, -1):
        kernel = eye + matmul(scaled, kernel) / k  # Horner: I + A (I + A/2 (... (I + A/m)))
    for _ in range(squarings):
        kernel = matmul(kernel, kernel)
    return kernel


def _powers(kernel: jax.Array, count: int) -> jax.Array:
    """E^1..E^count `[..., count, N, N]` by doubling: log2(count) batched products, no loop."""
    powers = kernel[..., None, :, :]
    while (have := powers.shape[-3]) < count:  # E^(m+1..m+j) = E^m E^(1..j), only the powers needed
        more = matmul(powers[..., -1:, :, :], powers[..., : min(have, count - have), :, :])
        powers = jnp.concatenate([powers, more], axis=-3)
    return powers


def grid_factors(kernel: jax.Array, grid_points: int) -> tuple[jax.Array, jax.Array]:
    """The grid H(p_k) = E^k, k = 1..P, as products of two short stacks: with b = ceil(sqrt(P)),
    E^k = E^(b j) E^(i+1) for k = b j + i + 1. Returns (strides `[..., J, N, N]` = E^0, E^b,
    E^2b, ..., steps `[..., b + 1, N, N]` = E^1..E^(b+1)), about 2 sqrt(P) products where the
    whole grid takes P; the search (`factored_critical_index`) and the values at p^
    (`kernel_at`) read the grid from them without storing it."""
    block = math.isqrt(max(grid_points - 1, 0)) + 1  # ceil(sqrt(P))
    blocks = (grid_points - 1) // block + 1
    steps = _powers(kernel, block + 1)
    eye = jnp.broadcast_to(jnp.eye(kernel.shape[-1], dtype=kernel.dtype), kernel.shape)[..., None, :, :]
    if blocks == 1:
        return eye, steps
    return jnp.concatenate([eye, _powers(steps[..., block - 1, :, :], blocks - 1)], axis=-3), steps


def _grid_of(strides: jax.Array, steps: jax.Array, shift: int = 0) -> jax.Array:
    """E^(b j + i + 1 + shift) `[..., J, b, N, N]` for every j, i (shift 0 or 1)."""
    block = steps.shape[-3] - 1
    return matmul(strides[..., :, None, :, :], steps[..., None, shift : block + shift, :, :])


def spectral_grid(eigenvalues: jax.Array, vectors: jax.Array, grid_step: float, grid_points: int) -> jax.Array:
    """Eq. 4.4 on the grid: H(p_k) = sum_i exp(-lambda_i p_k) phi_i phi_i^T, k = 1..P,
    `[..., P, N, N]`, from a symmetric Laplacian's `eigh`."""
    times = grid_step * jnp.arange(1, grid_points + 1, dtype=eigenvalues.dtype)
    decay = jnp.exp(-times[:, None] * eigenvalues[..., None, :])  # [..., P, i]
    return jnp.einsum("...ki,...ui,...vi->...kuv", decay, vectors, vectors)


def heat_kernel_grid(laplacian: jax.Array, grid_step: float, grid_points: int, method: str = "expm") -> jax.Array:
    """H(p_k) for k = 1..P `[..., P, N, N]` by any route."""
    if method == "eigh":
        return spectral_grid(*jnp.linalg.eigh(laplacian), grid_step, grid_points)
    grid = _grid_of(*grid_factors(step_kernel(laplacian, grid_step, method), grid_points))
    return grid.reshape(grid.shape[:-4] + (-1,) + grid.shape[-2:])[..., :grid_points, :, :]


# --- eq. 4.5: the critical times ---------------------------------------------------------------
def relative_change(h: jax.Array, h_next: jax.Array) -> jax.Array:
    """Eq. 4.5's |H(p_{k+1}) - H(p_k)| / |H(p_k)|, infinite where H(p_k) = 0 (never stable)."""
    magnitude = jnp.abs(h)
    return jnp.where(magnitude > 0, jnp.abs(h_next - h) / jnp.where(magnitude > 0, magnitude, 1.0), jnp.inf)


def first_stable(h: jax.Array, h_next: jax.Array, threshold: float, steps: int) -> tuple[jax.Array, jax.Array]:
    """Eq. 4.5 on pairs of consecutive grid points laid out `[..., J, I, N, N]`, h = H(p_k) and
    h_next = H(p_{k+1}) for k = I j + i + 1 (points with k > `steps` = P - 1 are padding):
    (k^ `[..., N, N]` int32, the first k whose relative change to the next point is below
    `threshold`; `stable`, whether any is). One min-reduction, into which XLA fuses the
    products that make h and h_next, so that the grid is never stored."""
    passes = relative_change(h, h_next) < threshold
    offsets = jnp.arange(h.shape[-4] * h.shape[-3], dtype=jnp.int32).reshape(h.shape[-4:-2])[:, :, None, None]
    first = jnp.min(jnp.where(passes & (offsets < steps), offsets, steps), axis=(-4, -3))
    return first + 1, first < steps


def first_stable_on(grid: jax.Array, threshold: float) -> tuple[jax.Array, jax.Array]:
    """`first_stable` on a whole grid H(p_1..p_P) `[..., P, N, N]`."""
    points = grid[..., None, :, :, :]
    return first_stable(points[..., :-1, :, :], points[..., 1:, :, :], threshold, grid.shape[-3] - 1)


def critical_index(
    laplacian: jax.Array, grid_step: float, grid_points: int, threshold: float, method: str = "taylor"
) -> tuple[jax.Array, jax.Array]:
    """Eq. 4.5's search, without gradient: (k^ `[..., N, N]`, the grid index of p^; `stable`)."""
    laplacian = jax.lax.stop_gradient(laplacian)
    if method == "eigh":
        return first_stable_on(spectral_grid(*jnp.linalg.eigh(laplacian), grid_step, grid_points), threshold)
    return factored_critical_index(*grid_factors(step_kernel(laplacian, grid_step, method), grid_points), threshold, grid_points)


def factored_critical_index(strides, steps, threshold: float, grid_points: int) -> tuple[jax.Array, jax.Array]:
    """Eq. 4.5's search on the grid of `grid_factors`, without gradient."""
    strides, steps = jax.lax.stop_gradient((strides, steps))
    return first_stable(_grid_of(strides, steps), _grid_of(strides, steps, shift=1), threshold, grid_points - 1)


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
    index, stable = first_stable_on(spectral_grid(eigenvalues, vectors, grid_step, grid_points), threshold)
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


# --- H* with its gradient: powers of one step kernel (any graph) ------------------------------
def kernel_at(strides: jax.Array, steps: jax.Array, index: jax.Array) -> jax.Array:
    """H(p_k)_uv = (E^k)_uv for each pair's own grid index k = `index[..., u, v]` (in 1..P),
    `[..., N, N]`, from `grid_factors`: row u of E^(b j) times column v of E^(i+1), so that the
    gradient runs through two gathers and the factors' products only."""
    block = steps.shape[-3] - 1
    stride, step = jnp.divmod(jnp.maximum(index, 1) - 1, block)  # k = b j + i + 1
    rows = jnp.take_along_axis(jnp.swapaxes(strides, -3, -2), stride[..., None], axis=-2)  # [..., u, v, :] row u of E^(b j)
    columns = jnp.take_along_axis(jnp.moveaxis(steps, -1, -3), jnp.swapaxes(step, -1, -2)[..., None], axis=-2)
    return jnp.sum(rows * jnp.swapaxes(columns, -2, -3), axis=-1)  # columns: [..., v, u, :] column v of E^(i+1)


def stable_heat_kernel(
    weights: jax.Array, grid_step: float, grid_points: int, threshold: float, method: str = "taylor"
) -> jax.Array:
    """Eq. 4.5: H*_uv = H(p^(u, v))_uv where a grid point is stable, else 0; `[..., N, N]`
    from edge weights S `[..., N, N]` (eq. 4.2), differentiable in S. "taylor" and "eigh" need
    a symmetric S; "expm" (one `jax.scipy.linalg.expm`, then products) takes any."""
    laplacian = normalised_laplacian(weights)
    if method == "eigh":
        return spectral_stable_kernel(laplacian, grid_step, grid_points, threshold)
    strides, steps = grid_factors(step_kernel(laplacian, grid_step, method), grid_points)
    index, stable = factored_critical_index(strides, steps, threshold, grid_points)
    return jnp.where(stable, kernel_at(strides, steps, index), 0.0)
