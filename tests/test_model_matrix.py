"""Every entry point honours the model of its settings (issue 33, point 1): entry point x
model (full, bending-torsion, torsional, one paper variant). Each result equals the same
quantity by a second path under the same model, says which model made it, and differs
from the full model's where the physics differs.

At `omega = 2.0`, `eps = 0.05` (the issue's case) the four models' period-1 orbits are
stable with margins 0.0400 (full), 0.0423 (bending-torsion), 0.1718 (torsional) and 0.0191
(`full+paper-damping`); `paper-sign` diverges there, so the paper variant of the matrix
is `paper-damping`.

The default run holds the cheap rows (the margin, its gradient and the orbit measures
under the torsional reduction, the issue's report); the whole matrix carries `slow`.
"""

from __future__ import annotations

import jax
import numpy as np
import pytest

import gearjax
from gearjax import GearParams, SolverSettings

MODELS = ("full", "bending-torsion", "torsional", "full+paper-damping")
P = GearParams(omega=2.0, eps=0.05)


def _settings(model):
    return SolverSettings(model=model)


_ORBITS: dict = {}


def _orbit(model, params=P):
    key = (model, float(params.omega), float(params.xi))
    if key not in _ORBITS:
        _ORBITS[key] = gearjax.periodic_orbit(params, settings=_settings(model))
    return _ORBITS[key]


def _margin_of(orbit):
    return 1.0 - float(np.max(np.abs(np.asarray(orbit.multipliers))))


def _full_margin():
    return _margin_of(_orbit("full"))


def _check_margin(model):
    orb = _orbit(model)
    assert bool(orb.converged) and orb.model == gearjax._model.check_model(model)
    m = float(gearjax.stability_margin(P, settings=_settings(model)))
    assert m == pytest.approx(_margin_of(orb), abs=1e-9)
    if model != "full":
        assert abs(m - _full_margin()) > 1e-3  # the physics differs, and so does the margin
    return m


def _check_gradient(model, field="xi", h=1e-5):
    s = _settings(model)
    g = getattr(jax.grad(lambda q: gearjax.stability_margin(q, settings=s))(P), field)
    v = float(getattr(P, field))
    fd = (float(gearjax.stability_margin(P.replace(**{field: v + h}), settings=s))
          - float(gearjax.stability_margin(P.replace(**{field: v - h}), settings=s))) / (2 * h)  # fmt: skip
    assert float(g) == pytest.approx(fd, rel=1e-5, abs=1e-7)
    return float(g)


def _check_orbit_measures(model):
    s = _settings(model)
    om = gearjax.orbit_measures(P, settings=s)
    assert om.model == s.model
    assert float(om.margin) == pytest.approx(_margin_of(_orbit(model)), abs=1e-9)
    # The mesh measures of the orbit, by the sweep's observing integration from its state.
    mm = gearjax.mesh_measures(P, n_transient=0, n_record=4, y0=_orbit(model).y0, settings=s)
    assert mm.model == s.model
    assert float(om.mesh_force_rms) == pytest.approx(float(mm.mesh_force_rms), rel=1e-6)
    assert float(om.dte_rms) == pytest.approx(float(mm.dte_rms), rel=1e-6)
    return om


# -- the default run: the report, under the torsional reduction -------------------


def test_torsional_margin_is_the_torsional_orbit():
    m = _check_margin("torsional")
    assert m == pytest.approx(0.1718, abs=1e-4)  # the torsional margin, not the full 0.0400


@pytest.mark.slow  # compile-heavy: out of the default run, which stays within 5 min with empty caches
def test_torsional_margin_gradient_is_the_torsional_one():
    g = _check_gradient("torsional")
    assert g == pytest.approx(1.30, abs=0.01)  # the torsional d margin / d xi (full: 0.327)


@pytest.mark.slow  # compile-heavy (15 s cold); the margin and its gradient stay in the default run
def test_torsional_orbit_measures_are_the_torsional_orbit():
    om = _check_orbit_measures("torsional")
    full = gearjax.orbit_measures(P)
    assert abs(float(om.mesh_force_rms) - float(full.mesh_force_rms)) > 1e-4


def test_the_mesh_deflection_is_the_models():
    """`mesh_deflection` (what the figures draw) is the lambda the model integrates: the
    paper's printed sign under `"paper-sign"`, the model page's otherwise."""
    from gearjax._model import _mesh_force

    y = np.random.default_rng(3).normal(size=(5, 34))
    for model in ("full", "paper-sign", "torsional+paper-sign"):
        lam = np.asarray(gearjax.mesh_deflection(y, P, model))
        ref = np.asarray(_mesh_force(y.T, P, 0.0, 1.0, None, model)[0])
        np.testing.assert_allclose(lam, ref, rtol=1e-14, atol=1e-14)
    assert np.max(np.abs(np.asarray(gearjax.mesh_deflection(y, P, "paper-sign"))
                         - np.asarray(gearjax.mesh_deflection(y, P)))) > 1e-3  # fmt: skip


def test_static_map_has_no_default_model():
    from gearjax._integrate import StaticMap

    with pytest.raises(TypeError):
        StaticMap(1, 256)  # the model must be named
    assert StaticMap.of(_settings("torsional"), 1, 256).model == "torsional"


def test_commands_that_integrate_take_model():
    from gearjax.cli._main import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    integrating = ("sweep", "orbit", "attractors", "basins", "continue", "boundary", "optimize", "stable-range")
    for name in integrating:
        flags = {f for a in sub.choices[name]._actions for f in a.option_strings}
        assert "--model" in flags, name


# -- the whole matrix ---------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("model", MODELS)
def test_margin_and_gradient(model):
    _check_margin(model)
    _check_gradient(model)
    _check_orbit_measures(model)


@pytest.mark.slow
@pytest.mark.parametrize("model", MODELS)
def test_sweep_and_simulate(model, tmp_path):
    s = _settings(model)
    omegas = np.array([1.2, 2.0])
    r = gearjax.sweep(P, {"omega": omegas}, n_transient=20, n_record=5, settings=s, path=tmp_path / "s.h5",
                      output=gearjax.Output(components="all"), execution=gearjax.Execution(progress=False))  # fmt: skip
    assert r.spec.model == s.model
    assert gearjax.load(tmp_path / "s.h5").spec.model == s.model
    for i, w in enumerate(omegas):
        orb = gearjax.simulate(P.replace(omega=w), n_periods=25, settings=s)
        # The sweep's fused kernel and simulate's JAX step: one arithmetic, other roundings.
        np.testing.assert_allclose(np.asarray(r.poincare)[i], np.asarray(orb.poincare)[-5:], rtol=1e-6, atol=1e-7)


@pytest.mark.slow
@pytest.mark.parametrize("model", MODELS)
def test_analysis_and_lyapunov(model):
    s = _settings(model)
    orb = _orbit(model)
    # The largest Lyapunov exponent of a stable period-1 orbit: log |mu_1| / T.
    lam = np.asarray(gearjax.lyapunov(P, n_transient=0, n_record=300, n_align=300, k=2, y0=orb.y0, settings=s))
    T = 2 * np.pi / float(P.omega)
    # Of a complex pair the two exponents are both log|mu_1| / T (their mean converges
    # fastest); of a real leading multiplier, the first.
    mu = complex(np.asarray(orb.multipliers)[0])
    est = float(np.mean(lam)) if abs(mu.imag) > 1e-7 * abs(mu) else float(lam[0])
    assert est == pytest.approx(np.log(abs(mu)) / T, rel=2e-2)
    # The analysis of a point settled on the orbit: its period and multiplier.
    ys = np.asarray(gearjax.simulate(P, n_periods=64, y0=orb.y0, settings=s).poincare)[None, -32:]
    out = gearjax.analyse_points(P.replace(omega=np.array([2.0])), ys, ys[:, -1], np.zeros(1, np.int8),
                                 settings=s, execution=gearjax.Execution(chunk_size=1))  # fmt: skip
    assert int(np.asarray(out["motion_period"])[0]) == 1
    assert float(np.asarray(out["max_multiplier"])[0]) == pytest.approx(1.0 - _margin_of(orb), abs=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("model", MODELS)
def test_continuation_points_are_orbits(model):
    s = _settings(model)
    b = gearjax.continuation(P, "omega", bounds=(1.95, 2.05), settings=s, switch=False, max_points=6)
    assert b.settings.model == s.model
    k = len(b.values) // 2
    w = float(b.values[k])
    orb = gearjax.periodic_orbit(P.replace(omega=w), y0=b.states[k], settings=s)
    np.testing.assert_allclose(np.asarray(orb.y0), b.states[k], atol=1e-7)
    assert np.max(np.abs(b.multipliers[k])) == pytest.approx(1.0 - _margin_of(orb), abs=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("model", MODELS)
def test_attractor_is_the_orbit(model, tmp_path):
    s = _settings(model)
    orb = _orbit(model)
    a = gearjax.attractors(P, y0=np.asarray(orb.y0)[None] + np.zeros((4, 34)), n_transient=50, n_record=16,
                           settings=s)  # fmt: skip
    assert a.model == s.model and len(a) == 1 and int(a.period[0]) == 1
    np.testing.assert_allclose(a.states[0], np.asarray(orb.y0), atol=1e-6)
    gearjax.save(a, tmp_path / "a.h5")
    assert gearjax.load(tmp_path / "a.h5").model == s.model


@pytest.mark.slow
@pytest.mark.parametrize("model", MODELS)
def test_searches_end_where_the_margin_is_zero(model):
    s = _settings(model)
    r = gearjax.stable_range(P, "omega", bounds=(1.0, 3.0), settings=s, tol=1e-6)
    assert r.model == s.model
    ends = [(e, k, y) for e, k, y in ((r.lo, r.lo_kind, r.lo_state), (r.hi, r.hi_kind, r.hi_state))
            if k in gearjax.BIFURCATION_NAMES]  # the ends where the orbit loses stability
    assert ends
    for end, _, y in ends:
        assert abs(float(gearjax.stability_margin(P.replace(omega=end), y0=y, settings=s))) < 1e-4
    # The edge in (omega, F_e) through the box around that range.
    box = ((r.lo - 0.05, r.hi + 0.05), (0.55, 0.65))
    b = gearjax.boundary(P, ("omega", "F_e"), bounds=box, settings=s, max_points=4)
    assert b.settings.model == s.model
    for x, y in np.asarray(b.points)[:2]:
        near = min(ends, key=lambda e: abs(e[0] - x))[2]
        assert abs(float(gearjax.stability_margin(P.replace(omega=x, F_e=y), y0=near, settings=s))) < 1e-3


@pytest.mark.slow
def test_the_searches_take_newtons_options():
    """`shooting` reaches the searches' Newton solves: one iteration cannot find the
    orbit from a start far from it."""
    far = np.full(34, 3.0)
    for search in (lambda **kw: gearjax.stable_range(P, "omega", bounds=(1.6, 2.4), y0=far, **kw),
                   lambda **kw: gearjax.boundary(P, ("omega", "F_e"), bounds=((1.6, 2.4), (0.5, 0.7)), y0=far,
                                                 max_points=2, **kw)):  # fmt: skip
        with pytest.raises(ValueError, match="Newton did not converge|no period-1 orbit"):
            search(shooting=gearjax.Shooting(max_steps=1))


@pytest.mark.slow
@pytest.mark.parametrize("model", MODELS)
def test_optimize_reports_the_models_margin(model):
    s = _settings(model)
    r = gearjax.optimize(P, ("xi",), bounds=((0.08, 0.16),), starts=1, settings=s,
                         options=gearjax.OptimizeOptions(n_iterations=2, verify=0, compare=False))
    assert r.settings.model == s.model
    q = r.params(i=0)
    assert float(r.margin[0]) == pytest.approx(float(gearjax.stability_margin(q, settings=s)), abs=1e-8)
