"""The reference self-shadowing (render --reference): optical depth through the actual strands."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hairusd import _core


def _slab(n=2000, width=0.01, seed=0):
    """n straight hairs along x (length 2) filling the slab y in [-0.5, 0.5], z in [-1, 0]."""
    rng = np.random.default_rng(seed)
    y, z = rng.uniform(-0.5, 0.5, n), rng.uniform(-1, 0, n)
    a = np.stack([np.full(n, -1.0), y, z], 1)
    b = np.stack([np.full(n, 1.0), y, z], 1)
    pts = np.stack([a, b], 1).reshape(-1, 3)
    pad = np.array([[0, 0, -3], [0, 0, -3.001], [0, 0, 2], [0, 0, 2.001]])  # room around the slab
    pts = np.concatenate([pts, pad]).astype(np.float32)
    counts = np.array([2] * (n + 2), np.int32)
    widths = np.concatenate([np.full(2 * n, width), np.zeros(4)]).astype(np.float32)
    return pts, counts, widths, math.pi / 4 * width * 2 * n / 2.0  # sigma = pi/4 * w * L * n / V


@pytest.mark.parametrize("z0,fraction", [(-2.5, 1.0), (-0.5, 0.5), (0.5, 0.0)])
def test_optical_depth_through_a_slab_of_hair_matches_the_closed_form(z0, fraction):
    pts, counts, widths, sigma = _slab()
    volume = _core.ShadowVolume()
    volume.build(pts, counts, widths, 64)
    tau = volume.optical_depth(np.array([[0.1, 0.05, z0]], np.float32), np.array([[0, 0, 1.0]], np.float32))[0]
    # the splat blurs the slab's faces by about a voxel (5/64 here)
    assert tau == pytest.approx(sigma * fraction, abs=0.08 * sigma)


def test_oblique_rays_see_more_hair():
    pts, counts, widths, sigma = _slab()
    volume = _core.ShadowVolume()
    volume.build(pts, counts, widths, 64)
    d = np.array([[0.0, 0.6, 0.8]], np.float32)  # 1/cos = 1.25 times the path through the slab
    tau = volume.optical_depth(np.array([[0.0, -1.2, -2.0]], np.float32), d)[0]  # crosses z = -1 at y = -0.45
    assert tau == pytest.approx(1.25 * sigma, rel=0.1)
