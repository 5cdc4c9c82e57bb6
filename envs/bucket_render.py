"""Side-view rendering of the bucket-loading task by direct numpy rasterising (no matplotlib).

Draws, in a fixed world window that follows the loader: sky, ground, the pile (trapezoid), the
loader body and wheels, the boom (thick segment), the bucket (polygon) and the material in it
(a band along the bucket floor whose height grows with the fill rate). Convex polygons are filled
with half-plane tests over their bounding boxes; a 400x240 frame costs about 4 ms here.
"""

from __future__ import annotations

import numpy as np

from drlr.envs.bucket_dynamics import LoaderParams

SKY = (205, 225, 240)
GROUND = (120, 100, 80)
PILE = (194, 160, 110)
BODY = (230, 170, 30)
WHEEL = (40, 40, 40)
BOOM = (200, 140, 20)
BUCKET = (90, 90, 90)
MATERIAL = (150, 110, 60)
VIEW_W = 10.0  # m of world shown horizontally


def _fill_convex(
    img: np.ndarray, px: np.ndarray, pz: np.ndarray, poly: np.ndarray, color: tuple
) -> None:
    """Paint the convex polygon ``poly`` ([K, 2] world points, any winding) into ``img``.

    ``px`` is the pixel centres' world x per column ([W]), ``pz`` their world z per row ([H]); only
    the polygon's bounding box is tested.
    """
    cols = np.nonzero((px >= poly[:, 0].min()) & (px <= poly[:, 0].max()))[0]
    rows = np.nonzero((pz >= poly[:, 1].min()) & (pz <= poly[:, 1].max()))[0]
    if cols.size == 0 or rows.size == 0:
        return
    x, z = np.meshgrid(px[cols], pz[rows])
    centre = poly.mean(0)
    inside = np.ones(x.shape, dtype=bool)
    for k in range(len(poly)):
        a, b = poly[k], poly[(k + 1) % len(poly)]
        nx, nz = -(b[1] - a[1]), b[0] - a[0]
        sign = np.sign(nx * (centre[0] - a[0]) + nz * (centre[1] - a[1])) or 1.0
        inside &= sign * (nx * (x - a[0]) + nz * (z - a[1])) >= 0
    view = img[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
    view[inside] = color


def _segment(a: np.ndarray, b: np.ndarray, half_width: float) -> np.ndarray:
    d = (b - a) / max(np.linalg.norm(b - a), 1e-9)
    n = np.array([-d[1], d[0]]) * half_width
    return np.stack([a + n, b + n, b - n, a - n])


def _to_world(p: LoaderParams, q: np.ndarray, x_load: float, b: tuple[float, float]) -> np.ndarray:
    """World position of bucket-frame point ``b`` (same formula as ``LoaderModel.point``)."""
    (s1, s2), (c1, c2) = np.sin(q), np.cos(q)
    x = p.pivot_x + x_load + p.boom_length * c1 + b[0] * c2 + b[1] * s2
    z = p.pivot_z + p.boom_length * s1 - b[0] * s2 + b[1] * c2
    return np.array([x, z])


def render_side_view(
    p: LoaderParams,
    q: np.ndarray,
    x_load: float,
    toe: float,
    tan_beta: float,
    pile_height: float,
    fill: float,
    height: int = 240,
    width: int = 400,
) -> np.ndarray:
    """Return the (height, width, 3) uint8 side view of one env state."""
    scale = width / VIEW_W
    x0, z0 = x_load - 2.5, -0.6
    px = x0 + (np.arange(width) + 0.5) / scale  # world x of each column
    pz = z0 + (height - np.arange(height) - 0.5) / scale  # world z of each row (top row highest)
    img = np.empty((height, width, 3), dtype=np.uint8)
    img[:] = SKY
    img[pz < 0] = GROUND
    top_x = toe + pile_height / max(tan_beta, 1e-6)
    _fill_convex(
        img,
        px,
        pz,
        np.array(
            [
                [toe, 0.0],
                [top_x, pile_height],
                [x0 + VIEW_W + 50, pile_height],
                [x0 + VIEW_W + 50, 0.0],
            ]
        ),
        PILE,
    )
    body = [[x_load - 3.0, 0.6], [x_load + 0.8, 0.6], [x_load + 0.8, 2.4], [x_load - 3.0, 2.4]]
    _fill_convex(img, px, pz, np.array(body), BODY)
    front = [[x_load + 0.8, 0.7], [x_load + 1.9, 1.4], [x_load + 1.9, 2.3], [x_load + 0.8, 2.4]]
    _fill_convex(img, px, pz, np.array(front), BODY)  # front frame carrying the boom pivot
    angles = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    for wx in (x_load - 2.0, x_load + 0.2):
        wheel = np.stack([wx + 0.75 * np.cos(angles), 0.75 + 0.75 * np.sin(angles)], 1)
        _fill_convex(img, px, pz, wheel, WHEEL)
    pivot = np.array([p.pivot_x + x_load, p.pivot_z])
    pin = _to_world(p, q, x_load, (0.0, 0.0))
    _fill_convex(img, px, pz, _segment(pivot, pin, 0.15), BOOM)
    bucket = np.stack([_to_world(p, q, x_load, b) for b in (p.back_top, p.heel, p.edge)])
    _fill_convex(img, px, pz, bucket, BUCKET)
    if fill > 0:
        level = 0.05 + 0.9 * min(fill, 1.0)
        inner = [p.heel, p.edge]
        top = [
            (
                p.heel[0] + (p.back_top[0] - p.heel[0]) * level,
                p.heel[1] + (p.back_top[1] - p.heel[1]) * level,
            ),
            (
                p.edge[0] * (1 - level) + p.back_top[0] * level,
                p.edge[1] * (1 - level) + p.back_top[1] * level,
            ),
        ]
        band = np.stack([_to_world(p, q, x_load, b) for b in (inner[0], inner[1], top[1], top[0])])
        _fill_convex(img, px, pz, band, MATERIAL)
    return img
