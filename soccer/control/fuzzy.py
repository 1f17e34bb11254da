"""Mamdani min-max fuzzy engine in numpy, and the paper's 12-rule controller (Table I).

Each universe [-U, U] carries 7 symmetric triangular sets NB, NM, NS, ZE, PS, PM, PB
centred at -U, -2U/3, ..., U with half-width U/3 (the edge sets are full triangles
centred on the universe ends, so their membership is 1 there). Inputs outside the
universe saturate at its edge. Rule strength = min of the antecedent memberships
(an omitted antecedent, "/" in Table I, is 1); each output set is clipped at the max
strength of the rules that conclude it (max aggregation). Defuzzification:

- ``"mom"`` (the paper's max criterion): mean of the maxima of the aggregated output,
  computed exactly over the (continuous) set of points at the maximum, i.e. the union of
  the plateaus of the sets reaching the top strength, clipped to the universe;
- ``"centroid"``: centre of gravity of the aggregated output (exact for the piecewise
  linear shape, used by the finer `pfc-delay` option);
- ``"weighted"``: strength-weighted mean of the set centres (a smooth, cheap variant).

If no rule fires (Table I has no rule for E_theta ZE and E_d ZE, so this happens at
E_theta = E_d = 0), the output is 0, as an implicit "ZE, ZE -> ZE, ZE" would give.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from soccer.control import law_kernels as kernels

FloatArray = NDArray[np.float64]
SET_NAMES = ("NB", "NM", "NS", "ZE", "PS", "PM", "PB")
_IDX = {n: i for i, n in enumerate(SET_NAMES)}
TIE_TOL = 1e-9  # strengths within this relative distance count as equal maxima
_K = np.arange(-3.0, 4.0)  # set centres in units of the set half-width


@dataclass(frozen=True)
class Universe:
    """A universe [-half_range, half_range] with the 7 standard symmetric triangles."""

    half_range: float

    @property
    def centres(self) -> FloatArray:
        return self.width * _K

    @property
    def width(self) -> float:
        """Half-width of each triangle (= spacing of the centres)."""
        return self.half_range / 3.0

    def fuzzify(self, x: ArrayLike) -> FloatArray:
        """Memberships (N, 7) of the crisp inputs x (N,), saturated to the universe."""
        z = np.clip(np.asarray(x, dtype=float).reshape(-1) / self.width, -3.0, 3.0)
        return np.maximum(0.0, 1.0 - np.abs(z[:, None] - _K[None, :]))

    def defuzzify(self, strength: FloatArray, method: str = "mom") -> FloatArray:
        """Crisp outputs (N,) from per-set clip levels (N, 7) of the aggregated output."""
        if method == "mom":
            return _mom(strength, self.centres, self.width, self.half_range)
        if method == "centroid":
            return _centroid(strength, self.centres, self.width, self.half_range)
        if method == "weighted":
            tot = strength.sum(axis=1)
            num = strength @ self.centres
            return np.where(tot > 0, num / np.where(tot > 0, tot, 1.0), 0.0)
        raise ValueError(f"unknown defuzzification method {method!r}")


def _mom(s: FloatArray, c: FloatArray, w: float, U: float) -> FloatArray:
    m = s.max(axis=1, keepdims=True)
    top = (s >= m * (1.0 - TIE_TOL)) & (m > 0)
    half = w * (1.0 - m)  # each top set is at its maximum on [c - half, c + half]
    lo = np.clip(c[None, :] - half, -U, U)
    hi = np.clip(c[None, :] + half, -U, U)
    length = np.where(top, hi - lo, 0.0)
    moment = np.where(top, 0.5 * (hi * hi - lo * lo), 0.0)
    # adjacent top sets overlap when m < 1/2: remove the doubly counted part
    both = top[:, :-1] & top[:, 1:]
    olo, ohi = lo[:, 1:], hi[:, :-1]
    ov = np.where(both & (ohi > olo), ohi - olo, 0.0)
    ovm = np.where(both & (ohi > olo), 0.5 * (ohi * ohi - olo * olo), 0.0)
    tot = length.sum(axis=1) - ov.sum(axis=1)
    mom = moment.sum(axis=1) - ovm.sum(axis=1)
    # a single point at the maximum (m == 1): the set centre(s)
    pts = np.where(top, c[None, :], 0.0).sum(axis=1) / np.maximum(top.sum(axis=1), 1)
    out = np.where(tot > 1e-12, mom / np.where(tot > 1e-12, tot, 1.0), pts)
    return np.where(m[:, 0] > 0, out, 0.0)


def _centroid(s: FloatArray, c: FloatArray, w: float, U: float) -> FloatArray:
    """Exact centre of gravity of the aggregated output, in closed form.

    Between two neighbouring centres only those two sets are non-zero; in the local
    coordinate u in [0, 1] the aggregate is max(min(a, 1-u), min(b, u)) and
    max(p, q) = p + q - min(p, q), where min(p, q) = min(h, u, 1-u) with h = min(a, b, 1/2).
    """
    a, b = s[:, :-1], s[:, 1:]
    h = np.minimum(np.minimum(a, b), 0.5)
    p = 1.0 - a
    # integrals over u of min(a, 1-u), min(b, u), min(h, u, 1-u) ...
    i1 = a * p + 0.5 * a * a
    i2 = b - 0.5 * b * b
    i3 = h - h * h
    # ... and their first moments (integral of u * f(u))
    m1 = 0.5 * a * p * p + 0.5 * a * a - a**3 / 3.0  # no cancellation for small a
    m2 = b**3 / 3.0 + 0.5 * b * (1.0 - b * b)
    m3 = 0.5 * i3
    area = i1 + i2 - i3  # per interval, in units of w
    mom = m1 + m2 - m3
    left = c[None, :-1]
    tot = area.sum(axis=1) * w
    first = (left * area * w + mom * w * w).sum(axis=1)
    return np.where(tot > 0, first / np.where(tot > 0, tot, 1.0), 0.0)


Rule = tuple[str | None, str | None, str, str]  # (E_theta, E_d) -> (omega, V)

# Table I: E_theta not ZE -> omega = E_theta's set, V ZE; E_theta ZE -> omega ZE, V = E_d's set.
TABLE_I: tuple[Rule, ...] = tuple(
    [(n, None, n, "ZE") for n in ("NM", "NS", "NB", "PS", "PM", "PB")]
    + [("ZE", n, "ZE", n) for n in ("NM", "NS", "NB", "PS", "PM", "PB")]
)


@dataclass
class FuzzyController:
    """Two inputs (E_theta rad, E_d m), two outputs (V m/s, omega rad/s), min-max Mamdani."""

    e_theta: Universe = field(default_factory=lambda: Universe(np.pi))
    e_d: Universe = field(default_factory=lambda: Universe(0.20))
    v: Universe = field(default_factory=lambda: Universe(2.0))
    omega: Universe = field(default_factory=lambda: Universe(2.0 * np.pi))
    rules: Sequence[Rule] = TABLE_I
    method: str = "mom"

    def __post_init__(self) -> None:
        r = len(self.rules)
        # antecedent index 7 = "any" (a column of ones)
        self._a_theta = np.array([_IDX[a] if a else 7 for a, _, _, _ in self.rules])
        self._a_d = np.array([_IDX[b] if b else 7 for _, b, _, _ in self.rules])
        self._c_omega = np.zeros((r, 7))
        self._c_v = np.zeros((r, 7))
        for k, (_, _, co, cv) in enumerate(self.rules):
            self._c_omega[k, _IDX[co]] = 1.0
            self._c_v[k, _IDX[cv]] = 1.0
        self._cons = np.concatenate([self._c_omega, self._c_v], axis=1)  # (R, 14)
        # what the compiled engine (soccer/control/kernels.py) takes: input widths, rules,
        # the unit universe's centres and width, the output ranges
        sets = np.array([[_IDX[co], 7 + _IDX[cv]] for _, _, co, cv in self.rules],
                        dtype=np.int64).reshape(r, 2)
        self.compiled = (self.e_theta.width, self.e_d.width, self._a_theta.astype(np.int64),
                         self._a_d.astype(np.int64), sets, _UNIT.centres, _UNIT.width)

    def strengths(self, e_theta: ArrayLike, e_d: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Aggregated clip level per output set: (omega (N, 7), V (N, 7))."""
        et = np.asarray(e_theta, dtype=float).reshape(-1)
        ed = np.asarray(e_d, dtype=float).reshape(-1)
        z = np.empty((et.size, 2))
        z[:, 0] = et / self.e_theta.width
        z[:, 1] = ed / self.e_d.width
        np.clip(z, -3.0, 3.0, out=z)
        mu = np.ones((et.size, 2, 8))  # index 7 = "any"
        np.maximum(0.0, 1.0 - np.abs(z[:, :, None] - _K), out=mu[:, :, :7])
        fire = np.minimum(mu[:, 0, self._a_theta], mu[:, 1, self._a_d])  # (N, R)
        agg = (fire[:, :, None] * self._cons[None]).max(axis=1)  # (N, 14)
        return agg[:, :7], agg[:, 7:]

    def infer(
        self, e_theta: ArrayLike, e_d: ArrayLike, method: str | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """Crisp (V m/s, omega rad/s), each (N,), for heading errors (rad) and E_d (m);
        compiled (`kernels.fuzzy_kernel`), the same as `infer_numpy`."""
        m = method or self.method
        if m not in METHODS:
            raise ValueError(f"unknown defuzzification method {m!r}")
        et = np.ascontiguousarray(e_theta, dtype=float).reshape(-1)
        ed = np.ascontiguousarray(e_d, dtype=float).reshape(-1)
        if et.size != ed.size:  # one of them a scalar
            et, ed = (np.ascontiguousarray(a) for a in np.broadcast_arrays(et, ed))
        return kernels.fuzzy_kernel(et, ed, *self.compiled, METHODS.index(m),
                                    self.v.half_range, self.omega.half_range)

    def infer_numpy(
        self, e_theta: ArrayLike, e_d: ArrayLike, method: str | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """`infer` in numpy: `strengths`, then `Universe.defuzzify` (the reference)."""
        m = method or self.method
        s_omega, s_v = self.strengths(e_theta, e_d)
        n = s_v.shape[0]
        both = np.concatenate([s_v, s_omega], axis=0)  # defuzzify once, in units of U
        out = _UNIT.defuzzify(both, m)
        return out[:n] * self.v.half_range, out[n:] * self.omega.half_range


_UNIT = Universe(1.0)
METHODS = ("mom", "centroid", "weighted")  # the kernels' method codes 0, 1, 2


def paper_fuzzy(method: str = "mom") -> FuzzyController:
    """The paper's controller: E_d +-0.20 m, E_theta +-pi, V +-2 m/s, omega +-2 pi rad/s."""
    return FuzzyController(method=method)
