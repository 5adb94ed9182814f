"""The radar pass compiled (numba): a line-by-line mirror of the NumPy reference.

Two kernels, one per half of :func:`radar_ego_env.radar.multi_cycle.sample_flat` around
its random draws (which stay in NumPy, from the radar's own generator, in the reference's
order, so the stream and the cycles are the same):

- :func:`visible_pairs`: what the radars see. Every (radar, point) pair of every cycle
  whose radar scans in the point's cycle, in the (cycle, radar, point) order the draws
  follow: the point in the radar's frame, field of view and range, and the line of sight
  against every box of the cycle (``_visible_many``'s separating-axis test).
- :func:`detections`: what the radars report. From the drawn numbers (detection mask,
  noise, clutter uniforms and counts, shuffle keys): Doppler, noise, the clutter rows
  and their velocity intervals, the shuffle within a radar and the per-radar cap.

Every floating-point operation is the reference's, in its order (complex products written
out as NumPy computes them), so the results are bit-identical to the NumPy path
(``tests/radar/test_compiled_radar.py``). Explicit signatures, ``cache=True``: compiled
once per machine, on the first import (the sampler imports this module on first use).
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numba import types
from numba.extending import intrinsic

from radar_ego_env.radar._compiled_arrays import first_columns, stable_argsort

__all__ = [
    "detections",
    "detections_of",
    "draw_cycles",
    "draws_of",
    "visible_pairs",
    "visible_pairs_of",
]

_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}

_f8 = types.float64[::1]
_c16 = types.complex128[::1]
_i8 = types.int64[::1]
_b1 = types.boolean[::1]
_f8_2 = types.float64[:, ::1]
_b1_2 = types.boolean[:, ::1]


def numpy_fuses_complex_products() -> bool:
    """Whether NumPy's complex multiply rounds like a fused multiply-add here.

    NumPy's SIMD loops (AVX2, AVX-512, NEON) compute ``(a + ib)(c + id)`` as
    ``fma(a, c, -b d) + i fma(a, d, b c)``; its baseline loops round every product. The
    kernels follow whichever this NumPy does on this machine."""
    a = np.full(64, complex(1.0 + 2.0**-30, 1.0))
    b = np.full(64, complex(1.0 - 2.0**-30, 1.0))
    return bool(np.all((a * b).real != 0.0))  # exactly -2**-60 when fused, else 0


def numpy_abs_by_ratio() -> bool:
    """Whether NumPy's complex ``abs`` is ``L sqrt(fma(S / L, S / L, 1))`` here (its SIMD
    loops; ``L, S`` the larger and smaller of ``|re|, |im|``) rather than libm's hypot."""
    z = np.full(64, complex(10.36752576194358, 17.98429963602969))
    return bool(np.all(np.abs(z) == 20.758627696046325))  # hypot: 20.75862769604632


FUSED = numpy_fuses_complex_products()
"""Whether the kernels multiply complex numbers with fused multiply-adds (as NumPy here)."""
ABS_BY_RATIO = numpy_abs_by_ratio()
"""Whether the kernels take complex magnitudes by NumPy's SIMD formula (else hypot)."""


@intrinsic
def _fma(typingctx, x, y, z):
    """``x * y + z`` rounded once (LLVM's ``llvm.fma.f64``)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        return builder.fma(*args)

    return sig, codegen


@numba.njit(
    types.UniTuple(types.float64, 2)(*(types.float64,) * 4, types.boolean), **_JIT, inline="always"
)
def _cmul(ar, ai, br, bi, fused):
    """``(ar + i ai) (br + i bi)`` as NumPy multiplies complex arrays (``fused``:
    :data:`FUSED`)."""
    if fused:
        return _fma(ar, br, -(ai * bi)), _fma(ar, bi, ai * br)
    return ar * br - ai * bi, ar * bi + ai * br


@numba.njit(types.float64(types.float64, types.float64, types.boolean), **_JIT, inline="always")
def _cabs(re, im, by_ratio):
    """``|re + i im|`` as NumPy computes it for complex arrays (``by_ratio``:
    :data:`ABS_BY_RATIO`)."""
    if not by_ratio:
        return math.hypot(re, im)
    re, im = abs(re), abs(im)
    larger, smaller = max(re, im), min(re, im)
    if larger == 0.0:
        return 0.0
    ratio = smaller / larger
    return larger * math.sqrt(_fma(ratio, ratio, 1.0))


def _groups(keys: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Entries grouped by key (stable): ``(order, start)`` with group ``g`` the entries
    ``order[start[g]:start[g + 1]]``."""
    count = np.zeros(n + 1, np.int64)
    for i in range(keys.shape[0]):
        count[keys[i] + 1] += 1
    for g in range(n):
        count[g + 1] += count[g]
    fill = count[:n].copy()
    order = np.empty(keys.shape[0], np.int64)
    for i in range(keys.shape[0]):
        order[fill[keys[i]]] = i
        fill[keys[i]] += 1
    return order, count


_groups = numba.njit(types.UniTuple(_i8, 2)(_i8, types.int64), **_JIT)(_groups)


@numba.njit(
    types.Tuple((_i8, _i8, _i8, _c16, _f8, _b1, _i8))(
        _c16, _i8, types.int64, _b1_2, _f8, _f8, _f8, _f8, types.float64, types.float64,
        types.float64, types.boolean, _c16, _c16, _f8_2, _i8, _i8, types.boolean, types.boolean,
    ),
    **_JIT,
)  # fmt: skip
def visible_pairs(
    points, point_cycle, n_cycles, scanning, mx, my, rot_re, rot_im, cos_fov, max_range,
    min_range, occlusion, box_centre, box_axis, box_half, box_cycle, point_owner, fused,
    abs_by_ratio,
):  # fmt: skip
    """The (radar, point) pairs in view, cycle by cycle, radar-major, then point order.

    Returns ``(sensor, point, cycle, seen, range, visible, pairs per cycle)``: ``seen``
    the point in the radar's frame (complex, m), ``visible`` whether the line of sight
    misses every box of the cycle (all True without ``occlusion``). ``fused`` and
    ``abs_by_ratio``: how NumPy rounds complex products and magnitudes here
    (:data:`FUSED`, :data:`ABS_BY_RATIO`; arguments, not frozen globals, so a numba cache
    never carries one machine's answer to another).
    """
    m = mx.shape[0]
    by_cycle, first = _groups(point_cycle, n_cycles)
    cap = 0
    for c in range(n_cycles):
        n_scan = 0
        for j in range(m):
            n_scan += scanning[c, j]
        cap += n_scan * (first[c + 1] - first[c])
    sensor = np.empty(cap, np.int64)
    point = np.empty(cap, np.int64)
    cycle = np.empty(cap, np.int64)
    seen = np.empty(cap, np.complex128)
    dist = np.empty(cap, np.float64)
    per_cycle = np.zeros(n_cycles, np.int64)
    n = 0
    for c in range(n_cycles):
        for j in range(m):
            if not scanning[c, j]:
                continue
            for e in range(first[c], first[c + 1]):
                p = by_cycle[e]
                a = points[p].real - mx[j]
                b = points[p].imag - my[j]
                lr, li = _cmul(a, b, rot_re[j], rot_im[j], fused)
                d = _cabs(lr, li, abs_by_ratio)
                inside = lr >= d * cos_fov and d <= max_range
                if min_range > 0.0:
                    inside = inside and d >= min_range
                if inside:
                    sensor[n] = j
                    point[n] = p
                    cycle[n] = c
                    seen[n] = complex(lr, li)
                    dist[n] = d
                    per_cycle[c] += 1
                    n += 1
    visible = np.ones(n, np.bool_)
    n_boxes = box_cycle.shape[0]
    if occlusion and n_boxes and n:
        boxes, box_first = _groups(box_cycle, n_cycles)
        eps = 1e-2  # multi_cycle.EPS_SHORTEN
        for i in range(n):
            c = cycle[i]
            j = sensor[i]
            scale = 0.5 - (0.5 * eps) / max(dist[i], eps)
            hr = seen[i].real * scale
            hi = seen[i].imag * scale
            tr, ti = rot_re[j], -rot_im[j]  # sensor -> vehicle
            for e in range(box_first[c], box_first[c + 1]):
                q = boxes[e]
                ar, ai = box_axis[q].real, -box_axis[q].imag  # vehicle -> box
                sr, si = _cmul(
                    mx[j] - box_centre[q].real, my[j] - box_centre[q].imag, ar, ai, fused
                )
                rr, ri = _cmul(tr, ti, ar, ai, fused)
                gr, gi = _cmul(hr, hi, rr, ri, fused)
                half_a, half_b = box_half[0, q], box_half[1, q]
                extent_a, extent_b = abs(gr), abs(gi)
                hit = abs(sr + gr) < half_a + extent_a
                hit = hit and abs(si + gi) < half_b + extent_b
                hit = hit and abs(sr * gi - si * gr) < half_a * extent_b + half_b * extent_a
                if hit and point_owner[point[i]] == q:
                    pr = points[point[i]].real - box_centre[q].real
                    pi = points[point[i]].imag - box_centre[q].imag
                    xr, xi = _cmul(pr, pi, ar, ai, fused)
                    if abs(xr) < half_a - eps and abs(xi) < half_b - eps:
                        hit = False
                if hit:
                    visible[i] = False
                    break
    return sensor[:n], point[:n], cycle[:n], seen[:n], dist[:n], visible, per_cycle


@numba.njit(
    types.Tuple((_f8_2, _i8))(
        _b1, _i8, _i8, _i8, _c16, _f8, _f8_2, _f8, _f8, _f8, _c16, types.int8[::1], _f8_2,
        _f8, _f8_2, _i8, _f8, types.boolean, _b1_2, _f8_2, _f8, _f8, types.boolean,
        types.float64, types.float64, types.int64,
    ),
    **_JIT,
)  # fmt: skip
def detections(
    detected, sensor, point, cycle, seen, dist, states, mx, my, yaw, velocities, labels, noise,
    sigma, clutter_u, n_clutter, shuffle_u, has_scanning, scanning, grid_theta, clutter_scale,
    clutter_offset, fixed_range, fixed_low, fixed_high, max_detections,
):  # fmt: skip
    """The rows ``(5, N)`` (azimuth, range, radial velocity, radar, label) of every cycle's
    detections, and their cycles (see ``sample_flat``): detections then clutter in each
    cycle, shuffled within each radar by ``shuffle_u``, the first ``max_detections`` of
    each radar kept. ``noise`` is ``(3, 0)`` without noise, ``clutter_u`` ``(5, 0)``
    without clutter, ``shuffle_u`` empty without any detection."""
    n_cycles = states.shape[0]
    m = mx.shape[0]
    n_det = 0
    for i in range(detected.shape[0]):
        n_det += detected[i]
    n_cl = clutter_u.shape[1]
    total = n_det + n_cl
    rows = np.empty((5, total))
    row_cycle = np.empty(total, np.int64)
    # detections, in pair order (cycle-sorted)
    noisy = noise.shape[1] > 0
    stat_low = np.zeros(n_cycles)
    stat_high = np.zeros(n_cycles)
    stat_count = np.zeros(n_cycles, np.int64)
    n = 0
    share, n_scanning = 1.0, m
    for i in range(detected.shape[0]):
        if not detected[i]:
            continue
        c, j, p = cycle[i], sensor[i], point[i]
        theta_s = math.atan2(seen[i].imag, seen[i].real)
        theta = theta_s + yaw[j]
        omega, vx, vy = states[c, 0], states[c, 1], states[c, 2]
        vsx = vx - omega * my[j]
        vsy = vy + omega * mx[j]
        v_d = (velocities[p].real - vsx) * math.cos(theta) + (velocities[p].imag - vsy) * math.sin(
            theta
        )
        label = labels[p]
        if label == 0:  # LABEL_STATIONARY: the noise-free span for the clutter
            if stat_count[c] == 0 or v_d < stat_low[c]:
                stat_low[c] = v_d
            if stat_count[c] == 0 or v_d > stat_high[c]:
                stat_high[c] = v_d
            stat_count[c] += 1
        r = dist[i]
        if noisy:
            theta_s = theta_s + sigma[0] * noise[0, n]
            r = abs(r + sigma[1] * noise[1, n])
            v_d = v_d + sigma[2] * noise[2, n]
        rows[0, n] = theta_s
        rows[1, n] = r
        rows[2, n] = v_d
        rows[3, n] = j
        rows[4, n] = label
        row_cycle[n] = c
        n += 1
    if n_cl:
        # each cycle's clutter interval (_clutter_intervals), then the rows (_clutter_rows)
        low = np.zeros(n_cycles)
        high = np.zeros(n_cycles)
        if not fixed_range:
            for c in range(n_cycles):
                if stat_count[c] > 0:
                    low[c], high[c] = stat_low[c], stat_high[c]
                if stat_count[c] < 2 and n_clutter[c] > 0:
                    lo, hi = math.inf, -math.inf
                    omega, vx, vy = states[c, 0], states[c, 1], states[c, 2]
                    for j in range(m):
                        if has_scanning and not scanning[c, j]:
                            continue
                        vsx = vx - omega * my[j]
                        vsy = vy + omega * mx[j]
                        for t in range(grid_theta.shape[1]):
                            th = grid_theta[j, t]
                            v = (0.0 - vsx) * math.cos(th) + (0.0 - vsy) * math.sin(th)
                            lo = min(lo, v)
                            hi = max(hi, v)
                    low[c], high[c] = lo, hi
                widen = max(0.0, 0.5 * (1.0 - (high[c] - low[c])))
                low[c], high[c] = low[c] - widen, high[c] + widen
        e = 0
        for c in range(n_cycles):
            if has_scanning:
                n_scanning = 0
                for j in range(m):
                    n_scanning += scanning[c, j]
                share = n_scanning / float(m)
            for _ in range(n_clutter[c]):
                if fixed_range:
                    span, lo = fixed_high - fixed_low, fixed_low
                else:
                    span, lo = high[c] - low[c], low[c]
                for row in range(5):
                    u = clutter_u[row, e]
                    if row == 2:
                        u = u * span
                    u = u * clutter_scale[row]
                    if row == 2:
                        u = u + lo
                    rows[row, n] = u + clutter_offset[row]
                if has_scanning:
                    pick = int(rows[3, n] * share)
                    pick = min(pick, n_scanning - 1)
                    for j in range(m):  # the pick-th scanning radar
                        if scanning[c, j]:
                            if pick == 0:
                                rows[3, n] = j
                                break
                            pick -= 1
                rows[3, n] = math.floor(rows[3, n])
                row_cycle[n] = c
                n += 1
                e += 1
    if total == 0:
        return rows, row_cycle
    # each cycle: its detections, then its clutter (stable by cycle); shuffled by key
    by_cycle, first = _groups(row_cycle, n_cycles)
    out = np.empty((5, total))
    out_cycle = np.empty(total, np.int64)
    key = np.empty(total)
    order = np.empty(total, np.int64)
    scratch = np.empty(total, np.int64)
    for c in range(n_cycles):
        a, b = first[c], first[c + 1]
        if b == a:
            continue
        for e in range(a, b):
            key[e - a] = rows[3, by_cycle[e]] + shuffle_u[e]
        stable_argsort(key, b - a, order, scratch)
        for e in range(b - a):
            src = by_cycle[a + order[e]]
            for row in range(5):
                out[row, a + e] = rows[row, src]
            out_cycle[a + e] = c
    # the per-radar cap (_capped)
    if total <= max_detections:
        return out, out_cycle
    counts = np.zeros(n_cycles * m, np.int64)
    for e in range(total):
        counts[out_cycle[e] * m + int(out[3, e])] += 1
    most = 0
    for g in range(n_cycles * m):
        most = max(most, counts[g])
    if most <= max_detections:
        return out, out_cycle
    start = np.empty(n_cycles * m, np.int64)
    acc = 0
    for g in range(n_cycles * m):
        start[g] = acc
        acc += counts[g]
    keep = np.zeros(total, np.bool_)
    n_keep = 0
    for e in range(total):
        rank = e - start[out_cycle[e] * m + int(out[3, e])]
        if rank < max_detections:
            keep[e] = True
            n_keep += 1
    capped = np.empty((5, n_keep))
    capped_cycle = np.empty(n_keep, np.int64)
    k = 0
    for e in range(total):
        if keep[e]:
            for row in range(5):
                capped[row, k] = out[row, e]
            capped_cycle[k] = out_cycle[e]
            k += 1
    return capped, capped_cycle


_GENERATOR = numba.typeof(np.random.default_rng(0))


@numba.njit(
    types.Tuple((_f8_2, _f8_2, _i8, _f8))(
        _GENERATOR, _b1, _i8, _f8, types.float64, types.boolean, types.float64
    ),
    **_JIT,
)  # fmt: skip
def draw_cycles(rng, keep, n_pairs, shares, detection_probability, noisy, clutter_rate):
    """Every cycle's draws without faults (``multi_cycle._draw_cycles``), from the radar's
    own generator in the reference's order: detection (``keep`` updated in place), noise,
    clutter count and clutter, the shuffle. numba's ``Generator`` methods draw NumPy's
    numbers (the generator's state advances alike). Returns noise ``(3, N)`` (``(3, 0)``
    without noise), clutter uniforms ``(5, Nc)``, clutter per cycle, shuffle keys."""
    n_cycles = n_pairs.shape[0]
    n_all = keep.shape[0]
    noise = np.empty((3, n_all if noisy else 0))
    n_clutter = np.zeros(n_cycles, np.int64)
    clutter = np.empty((5, 64))
    shuffle = np.empty(n_all + 64)
    n_det = 0
    n_cl = 0
    n_sh = 0
    end = 0
    for c in range(n_cycles):
        p = n_pairs[c]
        start = end
        end = start + p
        if detection_probability < 1.0 and p:
            u = rng.random(p)
            for i in range(p):
                keep[start + i] = keep[start + i] and u[i] < detection_probability
        n = 0
        for i in range(start, end):
            n += keep[i]
        if n and noisy:
            z = rng.standard_normal(3 * n)
            for row in range(3):
                for i in range(n):
                    noise[row, n_det + i] = z[row * n + i]
        n_det += n
        count = 0
        if clutter_rate > 0.0:
            count = rng.poisson(clutter_rate * shares[c])
            n_clutter[c] = count
        if count:
            if n_cl + count > clutter.shape[1]:
                grown = np.empty((5, 2 * (n_cl + count)))
                for row in range(5):
                    for i in range(n_cl):
                        grown[row, i] = clutter[row, i]
                clutter = grown
            u = rng.random(5 * count)
            for row in range(5):
                for i in range(count):
                    clutter[row, n_cl + i] = u[row * count + i]
            n_cl += count
        total = n + count
        if total:
            if n_sh + total > shuffle.shape[0]:
                grown_s = np.empty(2 * (n_sh + total))
                for i in range(n_sh):
                    grown_s[i] = shuffle[i]
                shuffle = grown_s
            u = rng.random(total)
            for i in range(total):
                shuffle[n_sh + i] = u[i]
            n_sh += total
    return (
        first_columns(noise, n_det),
        first_columns(clutter, n_cl),
        n_clutter,
        shuffle[:n_sh].copy(),
    )


# --------------------------------------------------------------------------- callers


def visible_pairs_of(g: Any, inputs: Any) -> tuple[np.ndarray, ...]:
    """``multi_cycle._visible_pairs`` of a ``SensorGeometry`` and ``CycleInputs`` by
    :func:`visible_pairs`."""
    cfg = g.config
    n_cycles = inputs.n_cycles
    k = inputs.points.shape[0]
    scanning = inputs.scanning
    if scanning is None:
        scanning = np.ones((n_cycles, g.n_sensors), dtype=bool)
    owner = inputs.point_owner
    owner = np.full(k, -1, np.int64) if owner is None else owner.astype(np.int64, copy=False)
    to_sensor_cos, to_sensor_sin = g.columns[:2]
    return visible_pairs(
        np.ascontiguousarray(inputs.points, dtype=complex),
        np.ascontiguousarray(inputs.point_cycle, dtype=np.int64),
        n_cycles,
        np.ascontiguousarray(scanning, dtype=bool),
        g.mx,
        g.my,
        to_sensor_cos,
        to_sensor_sin,
        g.cos_fov,
        float(cfg.max_range),
        float(cfg.min_range),
        bool(cfg.occlusion),
        np.ascontiguousarray(inputs.box_centre, dtype=complex),
        np.ascontiguousarray(inputs.box_axis, dtype=complex),
        np.ascontiguousarray(inputs.box_half, dtype=float).reshape(2, -1),
        np.ascontiguousarray(inputs.box_cycle, dtype=np.int64),
        np.ascontiguousarray(owner),
        FUSED,
        ABS_BY_RATIO,
    )


def detections_of(
    g: Any,
    inputs: Any,
    draws: Any,
    sensor: np.ndarray,
    point: np.ndarray,
    cycle: np.ndarray,
    seen: np.ndarray,
    ranges: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """``multi_cycle._detections`` (a ``SensorGeometry``, ``CycleInputs``, the pass's
    ``CycleDraws`` and the pairs) by :func:`detections`."""
    cfg = g.config
    n_cycles = inputs.n_cycles
    has_scanning = inputs.scanning is not None
    scanning = inputs.scanning if has_scanning else np.ones((n_cycles, g.n_sensors), bool)
    fixed = cfg.clutter_velocity_range
    sigma, clutter_scale, clutter_offset = g.columns[2:]
    return detections(
        draws.keep,
        sensor,
        point,
        cycle,
        seen,
        ranges,
        np.ascontiguousarray(inputs.states, dtype=float),
        g.mx,
        g.my,
        g.yaw,
        np.ascontiguousarray(inputs.velocities, dtype=complex),
        np.ascontiguousarray(inputs.labels, dtype=np.int8),
        _joined(draws.noise, 3),
        sigma,
        _joined(draws.clutter, 5),
        np.asarray(draws.n_clutter, dtype=np.int64),
        _joined(draws.shuffle, 1)[0],
        has_scanning,
        np.ascontiguousarray(scanning, dtype=bool),
        g.grid_theta,
        clutter_scale,
        clutter_offset,
        fixed is not None,
        float(fixed[0]) if fixed is not None else 0.0,
        float(fixed[1]) if fixed is not None else 0.0,
        int(cfg.max_detections),
    )


_NO_ROWS = {rows: np.zeros((rows, 0)) for rows in (1, 3, 5)}


def _joined(parts: Any, rows: int) -> np.ndarray:
    """``(rows, N)`` the draws of all cycles: the kernel's array, or the NumPy loop's
    per-cycle parts joined."""
    if isinstance(parts, np.ndarray):
        return parts.reshape(rows, -1)
    if not parts:
        return _NO_ROWS[rows]
    return np.concatenate(parts, axis=-1).reshape(rows, -1)


def draws_of(g: Any, inputs: Any, rng: np.random.Generator, keep: np.ndarray, n_pairs: np.ndarray):
    """``multi_cycle._draw_cycles`` without faults by :func:`draw_cycles`: the same
    numbers from ``rng``, as arrays (``keep`` updated in place)."""
    cfg = g.config
    m = g.n_sensors
    if inputs.scanning is None:
        shares = np.ones(inputs.n_cycles)
    else:
        shares = inputs.scanning.sum(axis=1) / float(m)
    noise, clutter, n_clutter, shuffle = draw_cycles(
        rng,
        keep,
        np.ascontiguousarray(n_pairs, dtype=np.int64),
        shares,
        float(cfg.detection_probability),
        bool(g.any_noise),
        float(cfg.clutter_per_scan),
    )
    return keep, noise, clutter, n_clutter, shuffle
