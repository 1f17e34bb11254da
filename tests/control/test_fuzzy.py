"""Fuzzy engine: structure, properties, and the scikit-fuzzy oracle on a dense grid."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from soccer.control.fuzzy import SET_NAMES, TABLE_I, Universe, paper_fuzzy

PI = np.pi
pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")  # inside skfuzzy


def test_table_i_has_twelve_rules_and_no_ze_ze():
    assert len(TABLE_I) == 12
    assert ("ZE", "ZE") not in {(a, b) for a, b, _, _ in TABLE_I}


def test_memberships_partition_of_unity():
    u = Universe(0.2)
    x = np.linspace(-0.3, 0.3, 601)
    mu = u.fuzzify(x)
    assert mu.shape == (601, 7)
    assert np.allclose(mu.sum(axis=1), 1.0)
    assert np.allclose(u.fuzzify([-0.2, 0.2]), np.eye(7)[[0, 6]])


def test_mom_levels_and_no_rule_output():
    f = paper_fuzzy()
    v, w = f.infer([0.0, 0.0, 0.0, PI / 3, -2 * PI / 3], [0.0, 0.2 / 3, -0.2, 0.0, 0.0])
    assert np.allclose(v, [0.0, 2 / 3, -2.0, 0.0, 0.0])
    assert np.allclose(w, [0.0, 0.0, 0.0, 2 * PI / 3, -4 * PI / 3])


@settings(max_examples=200, deadline=None)
@given(et=st.floats(-4.0, 4.0), ed=st.floats(-0.3, 0.3))
def test_odd_symmetry_and_bounds(et, ed):
    for method in ("mom", "centroid", "weighted"):
        f = paper_fuzzy(method)
        v, w = f.infer([et, -et], [ed, -ed])
        assert np.allclose(v[0], -v[1], atol=1e-9) and np.allclose(w[0], -w[1], atol=1e-9)
        assert abs(v[0]) <= 2.0 + 1e-12 and abs(w[0]) <= 2 * PI + 1e-12


def test_vectorised_equals_rowwise():
    f = paper_fuzzy()
    rng = np.random.default_rng(0)
    et, ed = rng.uniform(-4, 4, 300), rng.uniform(-0.3, 0.3, 300)
    v, w = f.infer(et, ed)
    for i in range(0, 300, 17):
        vi, wi = f.infer(et[i : i + 1], ed[i : i + 1])
        assert vi[0] == v[i] and wi[0] == w[i]


def _skfuzzy_system(n_in: int = 601, n_out: int = 1201):
    ctrl = pytest.importorskip("skfuzzy.control")
    fuzz = pytest.importorskip("skfuzzy")

    def var(kind, name, U, n):
        uni = np.linspace(-U, U, n)
        if kind is ctrl.Antecedent:
            obj = kind(uni, name)
        else:
            obj = kind(uni, name, defuzzify_method="mom")
        w = U / 3
        for k, s in enumerate(SET_NAMES):
            c = (k - 3) * w
            obj[s] = fuzz.trimf(uni, [c - w, c, c + w])
        return obj

    et = var(ctrl.Antecedent, "e_theta", PI, n_in)
    ed = var(ctrl.Antecedent, "e_d", 0.2, n_in)
    v = var(ctrl.Consequent, "v", 2.0, n_out)
    w = var(ctrl.Consequent, "omega", 2 * PI, n_out)
    rules = []
    for a, b, co, cv in TABLE_I:
        ante = et[a] if b is None else et[a] & ed[b]
        rules.append(ctrl.Rule(ante, (w[co], v[cv])))
    return ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules)), 4.0 / (n_out - 1)


def test_matches_scikit_fuzzy_on_dense_grid():
    sim, rel_step = _skfuzzy_system()
    f = paper_fuzzy("mom")
    # grid over both universes in steps of 1/4 set width: the edges, every set centre and
    # every crossover of two sets; plus random interior points
    rng = np.random.default_rng(7)
    pts = list(itertools.product(np.linspace(-PI, PI, 25), np.linspace(-0.2, 0.2, 25)))
    pts += list(zip(rng.uniform(-PI, PI, 120), rng.uniform(-0.2, 0.2, 120), strict=True))
    pts += [(0.3, 0.01), (0.3, 0.0), (-0.05, 0.15)]
    eps = 1e-7
    checked = 0
    for et, ed in pts:
        sim.reset()
        sim.input["e_theta"] = et
        sim.input["e_d"] = ed
        sim.compute()  # (0, 0): no rule fires; skfuzzy's mom of an all-zero set is 0 too
        got = np.array([sim.output.get("v", 0.0), sim.output.get("omega", 0.0)])
        # at exact ties of two rule strengths, rounding decides which maximum skfuzzy keeps;
        # accept our exact answer at the point or at a tiny perturbation of it
        cands = [(et, ed)] + [(et + a * eps, ed + b * eps * 0.1) for a in (-1, 1) for b in (-1, 1)]
        ok = False
        for ct, cd in cands:
            v, w = f.infer([ct], [cd])
            if abs(v[0] - got[0]) <= 2 * rel_step * 2.0 / 2 + 1e-6 and (
                abs(w[0] - got[1]) <= 2 * rel_step * PI + 1e-6
            ):
                ok = True
                break
        assert ok, (et, ed, got, f.infer([et], [ed]))
        checked += 1
    assert checked == len(pts)


def test_closed_form_centroid_matches_numerical_integration():
    u = Universe(1.0)
    rng = np.random.default_rng(0)
    s = rng.uniform(0, 1, (100, 7)) * (rng.uniform(0, 1, (100, 7)) < 0.5)
    y = np.linspace(-1, 1, 40001)
    mu = np.maximum(0, 1 - np.abs(y[:, None] - u.centres) / u.width)
    got = u.defuzzify(s, "centroid")
    for i in range(100):
        agg = np.minimum(s[i], mu).max(axis=1)
        ref = (agg * y).sum() / agg.sum() if agg.sum() > 0 else 0.0
        assert abs(ref - got[i]) < 1e-4
