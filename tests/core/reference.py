"""Plain per-beam loop references for the vectorised scores (SPEC 2.1, 2.2).

Written for clarity, not speed, directly from the SPEC wording; the tests compare the numpy
implementations against these.
"""

from __future__ import annotations

import math


def geometric_loop(ranges, r_min, r_max, alpha=0.6, var_max=2.0):
    """(r_geo, v, var, n_valid) by explicit loops; float64 arithmetic."""
    n = len(ranges)
    vals = []
    for b in ranges:
        b = float(b)
        if math.isfinite(b) and r_min < b < r_max:
            vals.append(b)
    k = len(vals)
    v = k / n
    if k == 0:
        var = 0.0
    else:
        mean = sum(vals) / k
        var = sum((b - mean) ** 2 for b in vals) / k
    s = 0.0 if k < 2 else max(0.0, 1.0 - var / var_max)
    return alpha * v + (1 - alpha) * s, v, var, k


def _median(values):
    xs = sorted(values)
    m = len(xs)
    if m % 2:
        return xs[m // 2]
    return (xs[m // 2 - 1] + xs[m // 2]) / 2.0


def pixel_depth(raw, encoding):
    """Depth of one pixel in the image's unit (mm for 16UC1, m for 32FC1), None if invalid."""
    if encoding == "16UC1":
        return None if int(raw) == 0 else int(raw)
    d = float(raw)
    return d if math.isfinite(d) and d > 0 else None


def window_median_loop(image, encoding, row, col, window):
    """Median in metres of the window's valid pixels (16UC1: median in mm, then / 1000)."""
    h = window // 2
    height, width = image.shape
    vals = []
    for r in range(row - h, row + h + 1):
        for c in range(col - h, col + h + 1):
            if 0 <= r < height and 0 <= c < width:
                d = pixel_depth(image[r, c], encoding)
                if d is not None:
                    vals.append(d)
    if not vals:
        return None
    med = _median(vals)
    return med / 1000.0 if encoding == "16UC1" else med


def cross_loop(ranges, angle_min, angle_increment, valid, k, width, height, matrix, image,
               encoding, window=3, agree_threshold=0.3, n_min=10, min_z=0.1):
    """(r_cross, n_compare, n_agree, compared beam indices) by explicit loops."""
    fx, fy, cx, cy = k[0][0], k[1][1], k[0][2], k[1][2]
    n_compare = n_agree = 0
    compared = []
    for i, d in enumerate(ranges):
        if not valid[i]:
            continue
        d = float(d)
        th = angle_min + i * angle_increment
        p = (d * math.cos(th), d * math.sin(th), 0.0)
        q = [sum(matrix[r][c] * p[c] for c in range(3)) + matrix[r][3] for r in range(3)]
        x, y, z = q
        if z <= min_z:
            continue
        u = math.floor(fx * x / z + cx + 0.5)
        v = math.floor(fy * y / z + cy + 0.5)
        if not (0 <= u < width and 0 <= v < height):
            continue
        d_cam = window_median_loop(image, encoding, v, u, window)
        if d_cam is None:
            continue
        n_compare += 1
        compared.append(i)
        if abs(z - d_cam) < agree_threshold:
            n_agree += 1
    r = n_agree / n_compare if n_compare >= n_min and n_compare > 0 else 0.0
    return r, n_compare, n_agree, compared
