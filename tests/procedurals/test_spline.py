"""Splines (eqs. 4-8), Bezier control points (eqs. 12-14) and span boxes (section 6.3)."""

from __future__ import annotations

import numpy as np
import pytest
from celhair._core import procedurals as core
from celhair.procedurals.field import Field
from celhair.schemas.skeleton import Skeletons

from tests.procedurals import grooms, oracle


def _eval(coef, t, order=0):
    return oracle.evaluate(coef, t, order)


@pytest.mark.parametrize("seed", range(5))
def test_natural_cubic_meets_eqs_6_to_8(seed):
    y = np.random.default_rng(seed).normal(size=9)
    c = core.spline_coefficients(y, "naturalCubic")
    assert c.shape == (8, 4)
    np.testing.assert_allclose(_eval(c, 0.0), y[:-1], atol=1e-12)  # interpolates (eq. 4, d_j)
    np.testing.assert_allclose(_eval(c, 1.0), y[1:], atol=1e-12)
    np.testing.assert_allclose(_eval(c[:-1], 1.0, 1), _eval(c[1:], 0.0, 1), atol=1e-12)  # eq. 6
    np.testing.assert_allclose(_eval(c[:-1], 1.0, 2), _eval(c[1:], 0.0, 2), atol=1e-12)  # eq. 7
    assert abs(_eval(c[0], 0.0, 2)) < 1e-12 and abs(_eval(c[-1], 1.0, 2)) < 1e-12  # eq. 8
    np.testing.assert_allclose(c, oracle.natural_cubic(y), atol=1e-12)


def test_catmull_rom_and_linear():
    y = np.random.default_rng(7).normal(size=6)
    c = core.spline_coefficients(y, "catmullRom")
    np.testing.assert_allclose(_eval(c, 0.0), y[:-1], atol=1e-12)
    np.testing.assert_allclose(_eval(c, 1.0), y[1:], atol=1e-12)
    # Interior tangent (y[j+1] - y[j-1]) / 2, pinned ends y[1] - y[0].
    np.testing.assert_allclose(_eval(c[1:], 0.0, 1), 0.5 * (y[2:] - y[:-2]), atol=1e-12)
    assert _eval(c[0], 0.0, 1) == pytest.approx(y[1] - y[0])
    lin = core.spline_coefficients(y, "linear")
    np.testing.assert_allclose(lin[:, :2], 0.0)
    np.testing.assert_allclose(lin[:, 2], np.diff(y))
    # A straight, evenly spaced line stays exactly linear in every kind.
    ramp = np.arange(5.0)
    for kind in ("naturalCubic", "catmullRom", "linear"):
        k = core.spline_coefficients(ramp, kind)
        np.testing.assert_allclose(k[:, :2], 0.0, atol=1e-12)


@pytest.mark.parametrize("spline", ["naturalCubic", "catmullRom", "linear"])
def test_bezier_control_points_reproduce_the_span_and_bound_it(spline):
    sk = grooms.random_groom(3)
    sk.spline = spline
    field = Field([sk])
    coef, bez = field.core.span_coefficients, field.core.span_bezier
    t = np.linspace(0, 1, 33)
    # Eq. 12 (Bernstein form) equals eq. 4 (power form) everywhere on the span.
    b = (
        bez[..., 0, None] * (1 - t) ** 3
        + 3 * bez[..., 1, None] * t * (1 - t) ** 2
        + 3 * bez[..., 2, None] * t**2 * (1 - t)
        + bez[..., 3, None] * t**3
    )
    np.testing.assert_allclose(b, _eval(coef[..., None, :], t), atol=1e-12)
    # Box of the control points grown by the span's largest radius holds the curve
    # and every sphere of its interpolated radius (convex hull, section 6.3).
    boxes = field.core.span_boxes
    xyz = _eval(coef[:, :3, None, :], t)  # (M, 3, T)
    r = _eval(coef[:, 3, None, :], t)  # (M, T)
    assert np.all(xyz - r[:, None, :] >= boxes[:, :3, None] - 1e-7)
    assert np.all(xyz + r[:, None, :] <= boxes[:, 3:, None] + 1e-7)
    # ... and is tight: grown by no more than the largest node radius plus overshoot.
    grow = boxes[:, 3:] - bez[:, :3].max(axis=2)
    assert np.all(grow <= bez[:, 3].max(axis=1)[:, None] + 1e-6)


def test_one_node_curve_is_a_sphere():
    sk = Skeletons(
        path="/Ball",
        points=[[0.1, 0.2, 0.3]],
        counts=[1],
        radius=[0.05],
        weight=[1.0],
        threshold=0.35,
        spline="linear",
    )
    field = Field([sk])
    assert field.span_count == 1
    rng = np.random.default_rng(0)
    d = rng.normal(size=(200, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    x_iso = 1 - np.sqrt(0.35 / 1.5)  # 1.5 (1 - x)^2 = T
    surface = np.array([0.1, 0.2, 0.3]) + d * 0.05 * x_iso
    np.testing.assert_allclose(field.value(surface), 0.0, atol=2e-6)
    g = field.gradient(surface)
    np.testing.assert_allclose(
        g / np.linalg.norm(g, axis=1, keepdims=True), -d, atol=1e-5
    )  # f falls outwards


@pytest.mark.parametrize("spline", ["naturalCubic", "catmullRom", "linear"])
def test_coincident_nodes_give_no_nan(spline):
    pts = np.array([[0, 0, 0], [0, 0, 0.05], [0, 0, 0.05], [0, 0, 0.05], [0, 0, 0.1]])
    sk = Skeletons(
        path="/W", points=pts, counts=[5], radius=np.full(5, 0.02), weight=np.ones(5), spline=spline
    )
    field = Field([sk])
    assert np.isfinite(field.core.span_coefficients).all() and np.isfinite(field.core.span_boxes).all()
    p = np.array([[0.0, 0.0, 0.05], [0.005, 0, 0.05], [0.01, 0.0, 0.02], [0, 0, 0.11]], np.float32)
    v, g = field.value_grad(p)
    assert np.isfinite(v).all() and np.isfinite(g).all()
    assert v[0] == pytest.approx(1.0 - 0.5, abs=1e-6)  # on the skeleton: f_density(0) w - T
