"""Pattern matching: blobs in field metres -> identified markers and robots without an id.

Pure. Any `marker.MarkerSpec`: each team-colour blob takes the spot blobs at about the
spot distance; exactly n_spots are needed. Sorted by angle, the widest gap marks the
front, which fixes the correspondence; a 2-D least-squares rigid fit of the template
(centre + spots) gives x, y, theta, and its residual the confidence. Spot colours give
the id. Anything ambiguous gets no id, never a guessed one (docs/vision.md, "Detection").
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from soccer.kernel.kinematics import wrap_angle
from soccer.vision import marker
from soccer.vision.detections import DetectorParams


def fit_template(
    points: NDArray[np.float64], pattern: marker.MarkerSpec = marker.PROJECT
) -> NDArray[np.float64]:
    """Rigid 2-D fits of pattern.template_points() to `points` (K, n+1, 2), same order.

    Returns (K, 4): x, y, theta, rms residual (metres / radians), vectorised over K.
    """
    t = pattern.template_points()
    pts = np.asarray(points, float).reshape(-1, len(t), 2)
    ta = t - t.mean(0)
    pm = pts.mean(axis=1)
    pa = pts - pm[:, None]
    s = np.sum(ta[:, 0] * pa[..., 1] - ta[:, 1] * pa[..., 0], axis=1)
    c = np.sum(ta[:, 0] * pa[..., 0] + ta[:, 1] * pa[..., 1], axis=1)
    th = np.arctan2(s, c)
    cos, sin = np.cos(th), np.sin(th)
    rot = np.stack([np.stack([cos, -sin], -1), np.stack([sin, cos], -1)], -2)  # (K, 2, 2)
    trans = pm - np.einsum("kij,j->ki", rot, t.mean(0))
    model = np.einsum("kij,nj->kni", rot, t) + trans[:, None]
    rms = np.sqrt(np.mean(np.sum((pts - model) ** 2, axis=2), axis=1))
    return np.column_stack([trans, wrap_angle(th), rms])


Match = tuple[int, float, float, float, float, int]
"""(id or -1, x, y, theta (NaN = unknown), confidence, team blob index)."""


def match_markers(
    blobs_xy: NDArray[np.float64],
    blobs_cls: NDArray[np.uint8],
    params: DetectorParams,
    blobs_area: NDArray[np.float64] | None = None,
    pattern: marker.MarkerSpec = marker.PROJECT,
) -> tuple[list[Match], int, list[Match]]:
    """Blobs in field metres -> identified [(id, x, y, theta, confidence, blob)], the
    rejected count, and the team blobs without an id [(-1, x, y, theta | NaN, conf, blob)]
    (theta when the spots fixed the heading but their colours are no code)."""
    team_idx = np.flatnonzero(np.isin(blobs_cls, marker.TEAM_CLASSES))
    spot_idx = np.flatnonzero(np.isin(blobs_cls, marker.SPOT_CLASSES))
    area = np.ones(len(blobs_cls)) if blobs_area is None else blobs_area
    n_spots = pattern.n_spots
    unknown: list[Match] = []
    if not len(team_idx):
        return [], 0, unknown
    lo = pattern.spot_distance_m * (1 - params.spot_dist_tol)
    hi = pattern.spot_distance_m * (1 + params.spot_dist_tol)
    centres = blobs_xy[team_idx]
    spots_xy = blobs_xy[spot_idx]
    dist = np.linalg.norm(centres[:, None] - spots_xy[None], axis=2)  # (T, S)
    near_all = (dist >= lo) & (dist <= hi)
    keep_t, keep_s = [], []
    for row, ti in enumerate(team_idx):
        near = np.flatnonzero(near_all[row])
        if len(near) < n_spots:
            if len(near) >= params.min_spots_unknown:  # a robot, but which one is not known
                ux, uy = (float(v) for v in blobs_xy[ti])
                unknown.append((-1, ux, uy, math.nan, 0.0, int(ti)))
            continue
        if len(near) > n_spots:  # a fragment: keep the largest n, the fit judges
            near = near[np.argsort(-area[spot_idx[near]], kind="stable")[:n_spots]]
        keep_t.append(ti)
        keep_s.append(spot_idx[near])
    if not keep_t:
        return [], len(team_idx), unknown
    ti_arr = np.array(keep_t)
    si = np.array(keep_s)  # (K, n) blob indices
    c = blobs_xy[ti_arr]
    rel = blobs_xy[si] - c[:, None]
    ang = np.arctan2(rel[..., 1], rel[..., 0])
    order = np.argsort(ang, axis=1)
    ang_sorted = np.take_along_axis(ang, order, axis=1)
    gaps = np.diff(np.concatenate([ang_sorted, ang_sorted[:, :1] + 2 * np.pi], axis=1), axis=1)
    widest = np.argmax(gaps, axis=1)
    second = np.sort(gaps, axis=1)[:, -2]
    clear_front = gaps.max(axis=1) - second >= math.radians(params.min_gap_margin_deg)
    # the spot after the widest gap (counter-clockwise) is the pattern's first spot
    k = (widest[:, None] + 1 + np.arange(n_spots)[None]) % n_spots
    seq = np.take_along_axis(order, k, axis=1)
    si = np.take_along_axis(si, seq, axis=1)
    pts = np.concatenate([c[:, None], blobs_xy[si]], axis=1)
    fits = fit_template(pts, pattern)
    rms = fits[:, 3]
    conf = np.exp(-((rms / params.residual_scale_m) ** 2))
    good = (rms <= params.max_residual_m) & clear_front
    pink = blobs_cls[si] == marker.PINK
    code = pattern.code_table[(pink << np.arange(n_spots)).sum(axis=1)]
    team = blobs_cls[ti_arr]
    out: list[Match] = []
    for j in np.flatnonzero(~good):
        tb = int(ti_arr[j])
        ux, uy = (float(v) for v in blobs_xy[tb])
        unknown.append((-1, ux, uy, math.nan, 0.0, tb))
    for j in np.flatnonzero(good):
        x, y, th = (float(v) for v in fits[j, :3])
        if code[j] < 0:  # geometry fine, colours no code: team and heading, no id
            unknown.append((-1, x, y, th, float(conf[j]), int(ti_arr[j])))
            continue
        rid = marker.TEAM_CLASSES.index(int(team[j])) * pattern.ids_per_team + int(code[j])
        out.append((rid, x, y, th, float(conf[j]), int(ti_arr[j])))
    return out, len(team_idx) - len(out), unknown


def dedupe(found: list[Match]) -> tuple[list[Match], list[Match]]:
    """Same marker seen from two overlapping regions -> once; same id far apart -> no id
    for either (returned second: a robot is there, which one is not known)."""
    if len({f[0] for f in found}) == len(found):
        return found, []
    by_id: dict[int, list[Match]] = {}
    for f in found:
        by_id.setdefault(f[0], []).append(f)
    out: list[Match] = []
    dropped: list[Match] = []
    for fs in by_id.values():
        xy = np.array([f[1:3] for f in fs])
        if np.all(np.linalg.norm(xy - xy[0], axis=1) < 0.01):
            out.append(max(fs, key=lambda f: f[4]))
        else:
            dropped += fs
    return out, dropped
