"""The ray pipeline's numpy passes (issue 14): ``geometry_term`` and ``shadow_rays`` evaluated in
cache-sized chunks give bit for bit what one numpy pass per operation over the whole block gives
(the plain formulas below, the code before the chunking), for every kind of light, whatever the
chunk size; and ``evaluate``'s blocks do not depend on the thread count."""
from __future__ import annotations

import numpy as np
import pytest

from core import matrix
from core.lights import DIRECTIONAL, NO_SPOT, OMNI, ORIENTED, LightSet


def plain_geometry_term(position, normal, lights):
    """G (b, l) float32 and the vectors (wx, wy, wz, d2), one numpy pass per operation over the
    whole block (no exact factor): the formula geometry_term must reproduce bit for bit."""
    is_dir = lights.kind == DIRECTIONAL
    lp = lights.position
    if np.any(is_dir):
        positional = (~is_dir).astype(np.float32)[None]
        wx, wy, wz = (lp[None, :, a] - position[:, a:a + 1] * positional for a in range(3))
    else:
        wx, wy, wz = (lp[None, :, a] - position[:, a:a + 1] for a in range(3))
    d2 = wx * wx
    d2 += wy * wy
    d2 += wz * wz
    inv_d = np.maximum(d2, np.float32(1e-30))
    np.sqrt(inv_d, out=inv_d)
    np.divide(np.float32(1), inv_d, out=inv_d)
    g = wx * normal[:, 0:1]
    g += wy * normal[:, 1:2]
    g += wz * normal[:, 2:3]
    np.maximum(g, 0, out=g)
    g *= inv_d
    oriented = lights.kind == ORIENTED
    if np.any(oriented):
        m = lights.normal * oriented[:, None]
        cos_l = wx * -m[None, :, 0]
        cos_l -= wy * m[None, :, 1]
        cos_l -= wz * m[None, :, 2]
        cos_l *= inv_d
        if np.any(lights.two_sided):
            cos_l[:, lights.two_sided] = np.abs(cos_l[:, lights.two_sided])
        cos_l += (~oriented).astype(np.float32)[None]
        np.maximum(cos_l, 0, out=cos_l)
        g *= cos_l
    spot = np.flatnonzero(lights.spot_cos > NO_SPOT)
    if len(spot):
        ax = lights.spot_axis[spot]
        c = -(wx[:, spot] * ax[None, :, 0] + wy[:, spot] * ax[None, :, 1] + wz[:, spot] * ax[None, :, 2])
        c *= inv_d[:, spot]
        sc, sm = lights.spot_cos[spot], lights.spot_smooth[spot]
        t = np.clip((c - sc) / np.where(sm > 0, sm, np.float32(1)), 0.0, 1.0)
        att = np.where(sm > 0, t * t * (3 - 2 * t), (c > sc).astype(np.float32))
    soft = np.flatnonzero(lights.soft_r2 > 0)
    if len(soft):
        c = lights.centre[soft][None, :, :] - position[:, None, :]
        dc2 = np.einsum("bli,bli->bl", c, c)
        g[:, soft] *= dc2 / (dc2 + lights.soft_r2[soft][None, :])
    g /= np.maximum(d2, np.maximum(lights.d2_min, np.float32(1e-30))[None, :])
    g[~np.isfinite(g)] = 0.0
    if len(spot):
        g[:, spot] *= att
    return g, (wx, wy, wz, d2)


def plain_shadow_rays(position, offset_normal, w, d2, is_dir, idx, delta):
    """(origins, directions (k, 3), tfar (k,)) float32 of the elements idx, the plain formulas."""
    n_lights = d2.shape[1]
    rows = idx // n_lights
    offset = offset_normal[rows] * np.float32(delta)
    positional = (~is_dir[idx % n_lights]).astype(np.float32)
    direction = np.stack([c.reshape(-1)[idx] - offset[:, a] * positional for a, c in enumerate(w)], 1)
    d = direction[:, 0] * direction[:, 0]
    d += direction[:, 1] * direction[:, 1]
    d += direction[:, 2] * direction[:, 2]
    np.sqrt(d, out=d)
    direction /= np.maximum(d, np.float32(1e-30))[:, None]
    d[positional == 0] = matrix.FAR
    return position[rows] + offset, direction, np.maximum(d - np.float32(2 * delta), np.float32(0))


def receivers(rng, b):
    position = rng.uniform(-3, 3, (b, 3)).astype(np.float32)
    normal = rng.normal(size=(b, 3))
    normal = (normal / np.linalg.norm(normal, axis=1, keepdims=True)).astype(np.float32)
    return position, normal


def mixed_lights(rng, n):
    """Every kind and option at once: omni with and without spot cones (hard and smooth), soft
    spheres, oriented one- and two-sided patches with a d² clamp, directional lights, and a light
    on a receiver (d² = 0)."""
    kind = rng.choice([OMNI, ORIENTED, DIRECTIONAL], n).astype(np.int8)
    position = rng.uniform(-4, 4, (n, 3))
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    position[kind == DIRECTIONAL] = direction[kind == DIRECTIONAL]
    spot = (kind == OMNI) & (rng.random(n) < 0.4)
    spot_cos = np.where(spot, rng.uniform(0.3, 0.9, n), NO_SPOT)
    spot_smooth = np.where(spot & (rng.random(n) < 0.5), rng.uniform(0.01, 0.2, n), 0.0)
    soft = (kind == OMNI) & ~spot & (rng.random(n) < 0.3)
    return LightSet.make(kind, position, rng.uniform(0, 5, (n, 3)), normal=direction,
                         spot_axis=np.where(spot[:, None], -direction, 0), spot_cos=spot_cos, spot_smooth=spot_smooth,
                         d2_min=np.where(kind == ORIENTED, rng.uniform(0, 0.5, n), 0),
                         two_sided=(kind == ORIENTED) & (rng.random(n) < 0.5),
                         centre=position + 0.01, soft_r2=np.where(soft, 0.2, 0))


@pytest.mark.parametrize("n_lights", [1, 37, 700, 5000])
@pytest.mark.parametrize("pass_elements", [1, 1000, 1 << 15])
def test_geometry_term_is_the_plain_formula_bit_for_bit(monkeypatch, n_lights, pass_elements):
    rng = np.random.default_rng(n_lights)
    position, normal = receivers(rng, 61)
    lights = mixed_lights(rng, n_lights)
    position[0] = lights.position[0] if lights.kind[0] != DIRECTIONAL else position[0]  # d² = 0 somewhere
    monkeypatch.setattr(matrix, "PASS_ELEMENTS", pass_elements)
    g, seg = matrix.geometry_term(position, normal, lights, exact=False)
    g_ref, (wx, wy, wz, d2) = plain_geometry_term(position, normal, lights)
    assert np.all(np.isfinite(g)) and np.all(g >= 0) and (n_lights == 1 or np.count_nonzero(g) > 0)
    for got, want in zip((g, *seg.w, seg.d2), (g_ref, wx, wy, wz, d2)):
        assert got.dtype == np.float32 and got.shape == want.shape
        np.testing.assert_array_equal(got.view(np.int32), want.view(np.int32))  # bit for bit, signed zeros too


@pytest.mark.parametrize("kinds", [(OMNI,), (ORIENTED,), (DIRECTIONAL,), (OMNI, DIRECTIONAL)])
def test_geometry_term_single_kinds_and_overflow(kinds):
    """One kind at a time (the fast paths), and a receiver whose d² overflows float32: G there is 0."""
    rng = np.random.default_rng(len(kinds) + kinds[0])
    position, normal = receivers(rng, 300)
    position[5] = (3e19, 0, 0)
    n = 2000
    kind = rng.choice(kinds, n).astype(np.int8)
    lights = LightSet.make(kind, rng.uniform(-4, 4, (n, 3)), np.ones((n, 3)), normal=np.tile([0, 0, -1.0], (n, 1)))
    with np.errstate(over="ignore", invalid="ignore"):  # d² overflows at receiver 5
        g, seg = matrix.geometry_term(position, normal, lights, exact=False)
        g_ref, ref = plain_geometry_term(position, normal, lights)
    np.testing.assert_array_equal(g.view(np.int32), g_ref.view(np.int32))
    for got, want in zip((*seg.w, seg.d2), ref):
        np.testing.assert_array_equal(got.view(np.int32), want.view(np.int32))
    positional = kind != DIRECTIONAL
    assert np.all(g[5, positional] == 0)


@pytest.mark.parametrize("kinds", ["mixed", "omni", "directional"])
@pytest.mark.parametrize("dense", [False, True])
@pytest.mark.parametrize("pass_elements", [1, 777, 1 << 15])
def test_shadow_rays_are_the_plain_formula_bit_for_bit(monkeypatch, kinds, dense, pass_elements):
    rng = np.random.default_rng(3 + dense)
    position, normal = receivers(rng, 90)
    lights = mixed_lights(rng, 1500)
    if kinds != "mixed":
        lights = lights.subset(np.flatnonzero(lights.kind == (OMNI if kinds == "omni" else DIRECTIONAL)))
    monkeypatch.setattr(matrix, "PASS_ELEMENTS", pass_elements)
    g, seg = matrix.geometry_term(position, normal, lights, exact=False)
    idx = np.arange(g.size) if dense else np.flatnonzero(g.reshape(-1) > 0)
    delta = 1e-4
    origin, direction, tfar = matrix.shadow_rays(position, normal, seg, None if dense else idx, delta)
    o_ref, d_ref, t_ref = plain_shadow_rays(position, normal, seg.w, seg.d2, seg.is_dir, idx, delta)
    for got, want in zip((origin, direction, tfar), (o_ref, d_ref, t_ref)):
        assert got.shape == want.shape and got.dtype == np.float32
        np.testing.assert_array_equal(got, want)
    assert np.all(np.isfinite(direction)) and np.all(tfar >= 0)
    assert np.allclose(np.linalg.norm(direction[tfar > 0], axis=1), 1, atol=1e-5)


@pytest.mark.parametrize("case", ["plain", "negative zero", "clamp"])
def test_directional_lights_alone_bit_for_bit(monkeypatch, case):
    """Directional lights only (the sky and the sun's samples) take the per-light path unless a
    light's vector has a −0 component, where lp − p·0 is +0 for receivers with p < 0; both give
    the plain formula's bits, with a d² clamp too."""
    rng = np.random.default_rng(11)
    position, normal = receivers(rng, 77)
    n = 3000
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    direction = direction.astype(np.float32)
    if case == "negative zero":
        direction[::7, 0] = -0.0
    lights = LightSet.make(DIRECTIONAL, direction, np.ones((n, 3)),
                           d2_min=rng.uniform(0, 2, n) if case == "clamp" else None)
    monkeypatch.setattr(matrix, "PASS_ELEMENTS", 5000)
    g, seg = matrix.geometry_term(position, normal, lights, exact=False)
    g_ref, ref = plain_geometry_term(position, normal, lights)
    assert np.count_nonzero(g) > 0
    for got, want in zip((g, *seg.w, seg.d2), (g_ref, *ref)):
        np.testing.assert_array_equal(got.view(np.int32), want.view(np.int32))
