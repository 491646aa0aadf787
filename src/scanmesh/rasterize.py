"""Z-buffer rasterization kernels: triangles with interpolated colours, round point splats
(and the normals that shade splats).

Screen conventions shared by both kernels: ``x`` grows to the right and ``y`` down, in
pixels; pixel ``(row, col)`` covers ``[col, col + 1) x [row, row + 1)`` and is sampled
at its centre. ``depth`` must be affine in screen space (``1 / distance`` for a
perspective camera, the camera z for an orthographic one) and **larger means nearer**.
Both kernels update ``zbuf (H, W) float64`` (start it at ``-inf``) and
``image (H, W, 3) float32`` in place.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def draw_triangles(x, y, depth, faces, corner_colors, zbuf, image, edge_width, edge_color):
    """Fill triangles ``faces (m, 3)`` over vertices ``x, y, depth (n,) float64``.

    ``corner_colors (m, 3, 3) float32``: the colour at each corner, interpolated
    linearly in screen space (equal corners give flat shading). Pixels closer than
    ``edge_width`` pixels to a triangle's edge take ``edge_color (3,)`` instead (no
    edges when ``edge_width <= 0``). Triangles with a non-finite or zero-area
    projection are skipped; both orientations are drawn.
    """
    height, width = zbuf.shape
    for f in range(faces.shape[0]):
        i0, i1, i2 = faces[f, 0], faces[f, 1], faces[f, 2]
        x0, y0, x1, y1, x2, y2 = x[i0], y[i0], x[i1], y[i1], x[i2], y[i2]
        d0, d1, d2 = depth[i0], depth[i1], depth[i2]
        if not (math.isfinite(x0 + y0 + x1 + y1 + x2 + y2) and math.isfinite(d0 + d1 + d2)):
            continue
        area = (x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0)
        if area == 0.0:
            continue
        c0 = max(math.floor(min(x0, x1, x2)), 0)
        c1 = min(math.ceil(max(x0, x1, x2)), width - 1)
        r0 = max(math.floor(min(y0, y1, y2)), 0)
        r1 = min(math.ceil(max(y0, y1, y2)), height - 1)
        if c0 > c1 or r0 > r1:
            continue
        inv = 1.0 / area
        # edge functions of the pixel centre (px, py), scaled so each is a barycentric weight
        a0, b0 = -(y2 - y1) * inv, (x2 - x1) * inv
        a1, b1 = -(y0 - y2) * inv, (x0 - x2) * inv
        a2, b2 = -(y1 - y0) * inv, (x1 - x0) * inv
        s0 = math.hypot(x2 - x1, y2 - y1) / abs(area)
        s1 = math.hypot(x0 - x2, y0 - y2) / abs(area)
        s2 = math.hypot(x1 - x0, y1 - y0) / abs(area)
        for row in range(r0, r1 + 1):
            py = row + 0.5
            px = c0 + 0.5
            w0 = a0 * (px - x1) + b0 * (py - y1)
            w1 = a1 * (px - x2) + b1 * (py - y2)
            w2 = a2 * (px - x0) + b2 * (py - y0)
            for col in range(c0, c1 + 1):
                if w0 >= 0.0 and w1 >= 0.0 and w2 >= 0.0:
                    d = w0 * d0 + w1 * d1 + w2 * d2
                    if d > zbuf[row, col]:
                        zbuf[row, col] = d
                        if edge_width > 0.0 and min(w0 / s0, w1 / s1, w2 / s2) < edge_width:
                            for k in range(3):
                                image[row, col, k] = edge_color[k]
                        else:
                            for k in range(3):
                                image[row, col, k] = w0 * corner_colors[f, 0, k] + w1 * corner_colors[f, 1, k] + w2 * corner_colors[f, 2, k]
                w0 += a0
                w1 += a1
                w2 += a2


@njit(cache=True)
def draw_points(x, y, depth, radius, colors, zbuf, image):
    """Splat points ``x, y, depth (n,) float64`` as discs of ``radius (n,)`` pixels, ``colors (n, 3) float32``.

    A disc covers the pixels whose centres lie within its radius of the point; the
    whole disc takes the point's depth. Non-finite points are skipped.
    """
    height, width = zbuf.shape
    for i in range(x.shape[0]):
        cx, cy, d, r = x[i], y[i], depth[i], radius[i]
        if not math.isfinite(cx + cy + d + r):
            continue
        r2 = r * r
        c0 = max(math.floor(cx - r), 0)
        c1 = min(math.ceil(cx + r), width - 1)
        r0 = max(math.floor(cy - r), 0)
        r1 = min(math.ceil(cy + r), height - 1)
        for row in range(r0, r1 + 1):
            dy = row + 0.5 - cy
            for col in range(c0, c1 + 1):
                dx = col + 0.5 - cx
                if dx * dx + dy * dy <= r2 and d > zbuf[row, col]:
                    zbuf[row, col] = d
                    for k in range(3):
                        image[row, col, k] = colors[i, k]
