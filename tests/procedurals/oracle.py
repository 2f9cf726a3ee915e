"""A small pure-numpy implementation of the field's equations, the tests' oracle.

It shares no code with the C++ kernel and takes a different route wherever one
exists: the natural spline from a dense solve of eqs. 6-8 (not a tridiagonal
sweep), the closest point from dense sampling refined by Newton (not Bernstein
root isolation), and every span of every curve visited (no boxes, no Embree).
The paper's closest-point iteration (section 6.2.1) is written out again,
vectorised, because its fixed iteration counts define its answer.
"""

from __future__ import annotations

import numpy as np

SAMPLES = 129


def density(x: np.ndarray) -> np.ndarray:
    """Eq. 10."""
    x = np.asarray(x, dtype=np.float64)
    return np.where(x > 1.0, 0.0, np.where(x > 1.0 / 3.0, 1.5 * (1.0 - x) ** 2, 1.0 - 3.0 * x**2))


def density_slope(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    return np.where(x > 1.0, 0.0, np.where(x > 1.0 / 3.0, -3.0 * (1.0 - x), -6.0 * x))


def natural_cubic(y: np.ndarray) -> np.ndarray:
    """(n-1, 4) power coefficients: the 4(n-1) unknowns solved densely from
    interpolation, C1 and C2 at inner nodes (eqs. 6, 7) and S'' = 0 at the ends (eq. 8)."""
    y = np.asarray(y, dtype=np.float64)
    n = y.size
    if n == 1:
        return np.array([[0.0, 0.0, 0.0, y[0]]])
    m = n - 1
    a = np.zeros((4 * m, 4 * m))
    rhs = np.zeros(4 * m)
    row = 0
    for j in range(m):
        k = 4 * j
        a[row, k + 3] = 1.0  # S_j(0) = y_j
        rhs[row] = y[j]
        row += 1
        a[row, k : k + 4] = 1.0  # S_j(1) = y_{j+1}
        rhs[row] = y[j + 1]
        row += 1
    for j in range(m - 1):
        k, k2 = 4 * j, 4 * (j + 1)
        a[row, [k, k + 1, k + 2]] = [3.0, 2.0, 1.0]  # S'_j(1) = S'_{j+1}(0)
        a[row, k2 + 2] = -1.0
        row += 1
        a[row, [k, k + 1]] = [6.0, 2.0]  # S''_j(1) = S''_{j+1}(0)
        a[row, k2 + 1] = -2.0
        row += 1
    a[row, 1] = 2.0  # S''_0(0) = 0
    row += 1
    a[row, [4 * (m - 1), 4 * (m - 1) + 1]] = [6.0, 2.0]  # S''_{N-2}(1) = 0
    return np.linalg.solve(a, rhs).reshape(m, 4)


def catmull_rom(y: np.ndarray) -> np.ndarray:
    """Uniform Catmull-Rom as a Hermite spline with tangents (y_{j+1} - y_{j-1}) / 2,
    the end nodes' phantom neighbours 2 y_0 - y_1 (pinned)."""
    y = np.asarray(y, dtype=np.float64)
    if y.size == 1:
        return np.array([[0.0, 0.0, 0.0, y[0]]])
    ext = np.concatenate([[2 * y[0] - y[1]], y, [2 * y[-1] - y[-2]]])
    tangent = 0.5 * (ext[2:] - ext[:-2])
    p0, p1, m0, m1 = y[:-1], y[1:], tangent[:-1], tangent[1:]
    # Hermite basis in power form.
    a = 2 * p0 - 2 * p1 + m0 + m1
    b = -3 * p0 + 3 * p1 - 2 * m0 - m1
    return np.stack([a, b, m0, p0], axis=1)


def linear(y: np.ndarray) -> np.ndarray:
    y = np.asarray(y, dtype=np.float64)
    if y.size == 1:
        return np.array([[0.0, 0.0, 0.0, y[0]]])
    return np.stack([np.zeros(y.size - 1), np.zeros(y.size - 1), np.diff(y), y[:-1]], axis=1)


SPLINES = {"naturalCubic": natural_cubic, "catmullRom": catmull_rom, "linear": linear}


def spans(points, counts, radius, weight, spline="naturalCubic"):
    """(M, 5, 4) coefficients of x, y, z, r, w per span and (M,) curve of each span."""
    points = np.asarray(points, np.float64)
    channels = np.column_stack([points, radius, weight])
    out, curve = [], []
    start = 0
    for c, n in enumerate(np.asarray(counts)):
        block = channels[start : start + n]
        coefs = np.stack([SPLINES[spline](block[:, ch]) for ch in range(5)], axis=1)
        out.append(coefs)
        curve += [c] * coefs.shape[0]
        start += n
    return np.concatenate(out), np.array(curve)


def evaluate(coef: np.ndarray, t: np.ndarray, order: int = 0) -> np.ndarray:
    """Channel values (or derivatives) of spans ``coef`` (..., 4) at t (broadcast)."""
    a, b, c, d = (coef[..., i] for i in range(4))
    if order == 0:
        return ((a * t + b) * t + c) * t + d
    if order == 1:
        return (3 * a * t + 2 * b) * t + c
    return 6 * a * t + 2 * b


def _positions(coef: np.ndarray, t: np.ndarray, order: int = 0) -> np.ndarray:
    """coef (M, 5, 4), t (P, M) -> (P, M, 3)."""
    return np.stack([evaluate(coef[None, :, k, :], t, order) for k in range(3)], axis=-1)


def _sq_distance(coef, p, t):
    e = _positions(coef, t) - p[:, None, :]
    return np.einsum("pmk,pmk->pm", e, e)


def _h(coef, p, t):
    e = _positions(coef, t) - p[:, None, :]
    d1 = _positions(coef, t, 1)
    d2 = _positions(coef, t, 2)
    return np.einsum("pmk,pmk->pm", e, d1), np.einsum("pmk,pmk->pm", d1, d1) + np.einsum("pmk,pmk->pm", e, d2)


def closest_exact(coef: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Closest parameter t (P, M) of every point to every span: the best of SAMPLES
    samples, refined by clamped Newton inside its neighbouring sample interval."""
    grid = np.linspace(0.0, 1.0, SAMPLES)
    pts = np.stack([evaluate(coef[:, k, None, :], grid[None, :]) for k in range(3)], axis=-1)  # (M, S, 3)
    diff = pts[None, :, :, :] - p[:, None, None, :]
    g = np.einsum("pmsk,pmsk->pms", diff, diff)
    best = np.argmin(g, axis=2)
    t = grid[best]
    lo = grid[np.maximum(best - 1, 0)]
    hi = grid[np.minimum(best + 1, SAMPLES - 1)]
    for _ in range(30):
        h, dh = _h(coef, p, t)
        step = np.where(dh > 0, h / np.where(dh > 0, dh, 1.0), 0.0)
        t = np.clip(t - step, lo, hi)
    return t


def closest_paper(coef: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Section 6.2.1: 4 quadratic-minimisation iterations from t = 0, 1/2, 1, then 4
    Newton iterations, then the span's ends compared."""
    shape = (p.shape[0], coef.shape[0])
    t = [np.zeros(shape), np.full(shape, 0.5), np.ones(shape)]
    t = np.stack(t, axis=-1)
    g = np.stack([_sq_distance(coef, p, t[..., i]) for i in range(3)], axis=-1)
    active = np.ones(shape, bool)
    for _ in range(4):
        t0, t1, t2 = t[..., 0], t[..., 1], t[..., 2]
        g0, g1, g2 = g[..., 0], g[..., 1], g[..., 2]
        num = (t1**2 - t2**2) * g0 + (t2**2 - t0**2) * g1 + (t0**2 - t1**2) * g2
        den = (t1 - t2) * g0 + (t2 - t0) * g1 + (t0 - t1) * g2
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = num / den
        active &= (den != 0) & np.isfinite(ratio)
        tn = np.clip(0.5 * np.where(active, ratio, 0.0), 0.0, 1.0)
        gn = _sq_distance(coef, p, tn)
        worst = np.argmax(g, axis=-1)
        take = active & (gn < np.take_along_axis(g, worst[..., None], -1)[..., 0])
        for arr, new in ((t, tn), (g, gn)):
            old = np.take_along_axis(arr, worst[..., None], -1)[..., 0]
            np.put_along_axis(arr, worst[..., None], np.where(take, new, old)[..., None], -1)
    tt = np.take_along_axis(t, np.argmin(g, axis=-1)[..., None], -1)[..., 0]
    newton = np.ones(shape, bool)
    for _ in range(4):
        h, dh = _h(coef, p, tt)
        newton &= dh > 0
        tt = np.where(newton, np.clip(tt - h / np.where(newton, dh, 1.0), 0.0, 1.0), tt)
    best = tt
    dbest = _sq_distance(coef, p, tt)
    for end in (0.0, 1.0):
        d = _sq_distance(coef, p, np.full(shape, end))
        best = np.where(d < dbest, end, best)
        dbest = np.minimum(d, dbest)
    return best


def field(
    p: np.ndarray,
    coef: np.ndarray,
    curve: np.ndarray,
    threshold: float,
    *,
    distance: str = "exact",
    primitive: str = "curve",
) -> tuple[np.ndarray, np.ndarray]:
    """(f (P,), grad f (P, 3)) of eq. 9 at points p, brute force over every span."""
    p = np.asarray(p, np.float64)
    t = closest_exact(coef, p) if distance == "exact" else closest_paper(coef, p)
    foot = _positions(coef, t)
    e = p[:, None, :] - foot
    dist = np.sqrt(np.einsum("pmk,pmk->pm", e, e))
    bez_r = _bezier(coef[:, 3, :])
    floor = 1e-4 * np.maximum(bez_r.max(axis=1), 0.0)
    r_raw = evaluate(coef[None, :, 3, :], t)
    r = np.maximum(r_raw, floor[None, :])
    w = evaluate(coef[None, :, 4, :], t)
    x = dist / r
    value = density(x) * w
    # Analytic gradient of one primitive (see field.hpp): grad t* from g'(t*) = 0.
    d1 = _positions(coef, t, 1)
    d2 = _positions(coef, t, 2)
    den = np.einsum("pmk,pmk->pm", d1, d1) - np.einsum("pmk,pmk->pm", e, d2)
    interior = (t > 0) & (t < 1) & (den > 0)
    gt = np.where(interior[..., None], d1 / np.where(interior, den, 1.0)[..., None], 0.0)
    dr = np.where(r_raw < r, 0.0, evaluate(coef[None, :, 3, :], t, 1))
    dw = evaluate(coef[None, :, 4, :], t, 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        n = np.where(dist[..., None] > 0, e / dist[..., None], 0.0)
    grad_x = n / r[..., None] - (dist * dr / r**2)[..., None] * gt
    grad = (w * density_slope(x))[..., None] * grad_x + (dw * density(x))[..., None] * gt
    if primitive == "span":
        return value.sum(axis=1) - threshold, grad.sum(axis=1)
    total = np.full(p.shape[0], -float(threshold))
    total_grad = np.zeros_like(p)
    rows = np.arange(p.shape[0])
    for c in np.unique(curve):
        cols = np.flatnonzero(curve == c)
        pick = cols[np.argmin(dist[:, cols], axis=1)]
        total += value[rows, pick]
        total_grad += grad[rows, pick]
    return total, total_grad


def _bezier(k: np.ndarray) -> np.ndarray:
    """Bezier control points (M, 4) of power coefficients (M, 4)."""
    a, b, c, d = (k[:, i] for i in range(4))
    return np.stack([d, d + c / 3, d + 2 * c / 3 + b / 3, a + b + c + d], axis=1)
