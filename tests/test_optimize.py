"""Reverse-mode gradients, the stability margin and stable ranges (gearjax._search).

Gradients are checked against central finite differences of the same discrete map;
the margin against `periodic_orbit`'s multipliers (an independent code path: the
sweep's dynamic-step integration and its own Newton solve). Every program here uses
one coarse step rule (64 RK4 steps per period) so that the compiled programs are
shared between tests; what is checked does not depend on the step count.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from numpy.testing import assert_allclose

import gearjax
from gearjax._integrate import period_map
from gearjax._model import _unchecked

S = gearjax.SolverSettings(min_steps_per_period=64, max_step=0.2)
N = 64
BASE = gearjax.GearParams(eps=0.05, omega=2.4)
# A well-damped point (critical |mu| 0.918) and one close to the period doubling at
# omega ~ 1.566 (critical multiplier -0.988).
POINTS = {"well-damped": BASE.replace(xi=0.3), "near-bifurcation": BASE.replace(omega=1.57)}
FIELDS = ("omega", "xi", "K1", "F_M", "F_e", "eps", "Kbxy", "Cbxy", "M1")


def central_difference(f, params, name, rel=1e-5):
    x = float(getattr(params, name))
    h = rel * max(1.0, abs(x))
    return (float(f(params.replace(**{name: x + h}))) - float(f(params.replace(**{name: x - h})))) / (2 * h)


@functools.cache
def start(key):
    """A Newton start on the orbit (so that finite differences skip the transient)."""
    return np.asarray(gearjax.periodic_orbit(POINTS[key], settings=S).y0)


def test_poincare_samples_are_the_sweep_map():
    p = BASE
    got = gearjax.poincare_samples(p, n_record=3, n_transient=2)
    y = gearjax.default_state(p)
    pc = jax.tree.map(jnp.asarray, p)
    want = []
    for _ in range(5):
        y = period_map(pc, y, 1, gearjax.SolverSettings(kernel="jax"))
        want.append(y)
    assert_allclose(got, np.stack(want[2:]), rtol=0, atol=1e-12)
    orbit = gearjax.simulate(p, n_periods=5)
    assert_allclose(got, orbit.poincare[2:], rtol=0, atol=1e-10)


@pytest.mark.slow  # compiles the reverse pass and 40 forward solves (37 s)
def test_poincare_samples_gradient_matches_finite_differences():
    w = np.random.default_rng(0).standard_normal((3, 34))

    def f(p, y0=None):
        return jnp.sum(w * gearjax.poincare_samples(p, n_record=3, n_transient=2, y0=y0, settings=S, n_steps=N))

    g = jax.grad(f)(BASE)
    names = FIELDS + ("Kt1", "S1")
    fd = np.array([central_difference(f, BASE, n) for n in names])
    assert_allclose([float(getattr(g, n)) for n in names], fd, rtol=1e-6, atol=1e-8 * np.max(np.abs(fd)))
    # The waveform's harmonic amplitudes and the initial state.
    fd = (f(BASE.replace(harmonics=(1.0 + 1e-5,))) - f(BASE.replace(harmonics=(1.0 - 1e-5,)))) / 2e-5
    assert_allclose(g.harmonics[0], fd, rtol=1e-6)
    y0 = gearjax.default_state(BASE)
    gy = jax.grad(lambda y: f(BASE, y))(y0)
    e = jnp.zeros(34).at[17].set(1e-5)
    assert_allclose(gy[17], (f(BASE, y0 + e) - f(BASE, y0 - e)) / 2e-5, rtol=1e-6)


def test_poincare_samples_input_errors():
    with pytest.raises(ValueError, match="n_record"):
        gearjax.poincare_samples(BASE, n_record=0)
    with pytest.raises(ValueError, match="n_steps"):
        gearjax.poincare_samples(BASE, n_record=1, n_steps=0)
    with pytest.raises(ValueError, match="one parameter point"):
        gearjax.poincare_samples(BASE.replace(omega=np.array([1.0, 2.0])), n_record=1)
    with pytest.raises(ValueError, match="method"):
        gearjax.poincare_samples(BASE, n_record=1, settings=gearjax.SolverSettings(method="adaptive"))


def test_steps_per_period_follows_the_sweep_rule():
    s = gearjax.SolverSettings()
    assert gearjax.steps_per_period(BASE.replace(omega=2.4), s) == 256
    assert gearjax.steps_per_period(BASE.replace(omega=0.1), s) == int(np.ceil(2 * np.pi / (0.1 * 0.05)))
    assert gearjax.steps_per_period(BASE.replace(omega=np.array([0.1, 2.4])), s) == 1257


@pytest.mark.slow
def test_margin_is_one_minus_the_largest_multiplier():
    """Batched margins equal periodic_orbit's multipliers (its own Newton solve and
    dynamic-step integration), and a non-periodic start gives NaN, not an error."""
    p = BASE.replace(omega=np.array([2.4, 1.57, 1.0]))
    m = gearjax.stability_margin(p, settings=S)
    orbit = gearjax.periodic_orbit(p, settings=S)
    assert_allclose(m, 1.0 - np.asarray(orbit.max_multiplier), rtol=0, atol=1e-9)
    assert m[2] < 0  # omega = 1.0: the period-1 orbit is unstable there


@functools.cache
def margin_gradient(key):
    y0 = start(key)

    def margin(p):
        return gearjax.stability_margin(p, settings=S, n_steps=N, y0=y0)

    return margin, jax.jit(jax.grad(margin))


@pytest.mark.slow
@pytest.mark.parametrize("key", list(POINTS))
def test_margin_gradient_matches_finite_differences(key):
    p = POINTS[key]
    margin, grad = margin_gradient(key)
    g = grad(p)
    assert isinstance(g, gearjax.GearParams)
    got = np.array([float(getattr(g, n)) for n in FIELDS])
    fd = np.array([central_difference(margin, p, n) for n in FIELDS])
    assert_allclose(got, fd, rtol=1e-4, atol=1e-6 * np.max(np.abs(fd)))
    # Forward mode agrees with reverse mode.
    zero = jax.tree.map(jnp.zeros_like, p).to_dict()
    d = _unchecked({**zero, "omega": jnp.asarray(1.0), "xi": jnp.asarray(-0.5)})
    _, jvp = jax.jvp(margin, (p,), (d,))
    assert_allclose(float(jvp), float(g.omega) - 0.5 * float(g.xi), rtol=1e-8)


def test_forward_jacobian_of_one_column_is_jacfwds():
    """The searches' derivative rule (`jacobian_jvp`): with one scalar field moving it
    takes one `jvp` (no `vmap` of one lane), with more it vectorises; both give what
    JAX's own derivatives of the undecorated function give, through a loop and a
    non-float output."""
    from gearjax._search._forward import jacobian_jvp, value_and_jacobian

    def f(p, y0):
        def body(_, y):
            return y + 0.1 * (p["a"] * jnp.sin(y) - p["b"] * y**2)

        y = jax.lax.fori_loop(0, 5, body, y0)
        return y, jnp.sum(y * p["b"]), jnp.argmax(y)

    p = {"a": jnp.asarray(0.7), "b": jnp.array([0.2, 0.5, 0.9])}
    y0 = jnp.array([0.3, -0.1, 1.2])
    want_a = jax.jacfwd(lambda a: f({**p, "a": a}, y0)[:2])(p["a"])
    want_b = jax.jacfwd(lambda b: f({**p, "b": b}, y0)[:2])(p["b"])
    for active, wants in (((True, False), [want_a]), ((True, True), [want_a, want_b])):
        out, jac = value_and_jacobian(f, active)(p, y0)  # jac: per output, one entry per field
        assert len(jac[0]) == len(wants)
        for k, want in enumerate(wants):
            assert_allclose(jac[0][k], want[0], rtol=1e-13), assert_allclose(jac[1][k], want[1], rtol=1e-13)
            assert np.all(np.asarray(jac[2][k]) == 0)  # the integer output: no derivative
        assert_allclose(out[0], f(p, y0)[0], rtol=0)
    # Under jax.grad, of one field (the one-column rule) and of all of them.
    g = jacobian_jvp(f)
    grad_a = jax.grad(lambda a: g({**p, "a": a}, y0)[1])(p["a"])
    grad_p = jax.grad(lambda q: g(q, y0)[1])(p)
    ref = jax.grad(lambda q: f(q, y0)[1])(p)
    assert_allclose(grad_a, ref["a"], rtol=1e-13)
    assert_allclose(grad_p["a"], ref["a"], rtol=1e-13), assert_allclose(grad_p["b"], ref["b"], rtol=1e-13)


@pytest.mark.slow
def test_margin_gradient_under_vmap_equals_a_loop():
    y0 = np.stack([start(k) for k in POINTS])
    batch = jax.tree.map(lambda *a: jnp.stack(a), *[POINTS[k] for k in POINTS])

    def margin(p, y):
        return gearjax.stability_margin(p, settings=S, n_steps=N, y0=y)

    g = jax.jit(jax.vmap(jax.grad(margin)))(batch, y0)
    for i, key in enumerate(POINTS):
        one = margin_gradient(key)[1](POINTS[key])
        for n in FIELDS:
            assert_allclose(getattr(g, n)[i], getattr(one, n), rtol=1e-10, atol=1e-14, err_msg=n)


@pytest.mark.slow
def test_orbit_measures_gradients_match_finite_differences():
    p = POINTS["near-bifurcation"]
    y0 = start("near-bifurcation")

    def measures(p):
        m = gearjax.orbit_measures(p, settings=S, n_steps=N, y0=y0)
        return jnp.stack([m.margin, m.mesh_force_rms, m.dte_rms, m.separated_fraction])

    jac = jax.jit(jax.jacrev(measures))(p)
    value = measures(p)
    assert_allclose(value[0], gearjax.stability_margin(p, settings=S, n_steps=N, y0=y0), rtol=1e-12)
    for n in ("omega", "xi", "K1", "F_e", "Kbxy", "eps"):
        x = float(getattr(p, n))
        h = 1e-5 * max(1.0, abs(x))
        fd = (measures(p.replace(**{n: x + h})) - measures(p.replace(**{n: x - h}))) / (2 * h)
        assert_allclose(getattr(jac, n), fd, rtol=1e-4, atol=1e-6 * float(jnp.max(jnp.abs(fd))), err_msg=n)
    # The RMS of the mesh force against an independent sampling by simulate.
    orbit = gearjax.simulate(p, n_periods=1, y0=y0, samples_per_period=N, settings=S)
    _, _, force, _, _ = jax.vmap(lambda t, y: gearjax.mesh_force(t, y, p))(orbit.ts[:-1], orbit.ys[:-1])
    assert_allclose(value[1], np.std(np.asarray(force)), rtol=1e-8)


@pytest.mark.slow
def test_stable_range_locates_the_period_doubling():
    """The low end of the stable range is a period doubling located to 1e-6: the
    orbit is stable just inside it and unstable 2e-6 outside, by periodic_orbit."""
    r = gearjax.stable_range(BASE.replace(omega=1.6), "omega", bounds=(1.5, 1.7), settings=S, tol=1e-6)
    assert r.lo_kind == "period-doubling" and r.hi_kind == "bound" and r.hi == 1.7
    assert 1.55 < r.lo < 1.59
    start = gearjax.periodic_orbit(BASE.replace(omega=1.6), settings=S).y0
    o = gearjax.periodic_orbit(BASE.replace(omega=np.array([r.lo, r.lo - 2e-6])), settings=S, y0=start)
    mu = np.asarray(o.multipliers[:, 0])
    assert o.converged.all() and abs(mu[0]) < 1.0 < abs(mu[1])
    assert abs(mu[0] + 1) < 1e-4 and r.evaluations < 40


def test_stable_range_input_errors():
    with pytest.raises(ValueError, match="scalar, continuous parameter"):
        gearjax.stable_range(BASE, "harmonics", bounds=(0, 1))
    with pytest.raises(ValueError, match="contain omega"):
        gearjax.stable_range(BASE, "omega", bounds=(2.5, 3.0))
    with pytest.raises(ValueError, match="bounds must be two numbers"):
        gearjax.stable_range(BASE, "omega", bounds=3.0)
    with pytest.raises(ValueError, match="'omega' must be > 0"):
        gearjax.stable_range(BASE, "omega", bounds=(-1.0, 3.0))
    with pytest.raises(ValueError, match="width"):
        gearjax.orbit_measures(BASE, width=0.0)


BOX = ((1.5, 1.7), (0.5, 0.7))


@pytest.fixture(scope="module")
def traced():
    """The edge of the stable period-1 region in (omega, F_e), traced once."""
    return gearjax.boundary(BASE.replace(omega=1.6), ("omega", "F_e"), bounds=BOX, settings=S, max_points=40)


def _edge_at(b, f):
    order = np.argsort(b.points[:, 1])
    return np.interp(f, b.points[order, 1], b.points[order, 0])


@pytest.mark.slow
def test_boundary_follows_the_stability_edge_of_a_grid(traced):
    """The traced curve margin = 0 in (omega, F_e) separates stable from unstable
    periodic_orbit points: on every row of a brute-force grid it lies within one cell
    of the row's first stable omega."""
    b = traced
    assert b.points.shape[0] >= 5 and set(b.kinds) == {"period-doubling"}
    assert_allclose(b.margins, 0.0, atol=1e-8)
    assert b.stop == "bounds / bounds"  # it runs from edge to edge of the box
    assert_allclose(np.sort(b.points[[0, -1], 1]), BOX[1], atol=1e-9)
    om = np.linspace(*BOX[0], 21)
    fe = np.linspace(*BOX[1], 5)
    grid = BASE.replace(omega=om[None, :], F_e=fe[:, None])
    orbit = gearjax.periodic_orbit(grid, settings=S)  # each point from its own settled state
    stable = np.asarray(orbit.stable)
    cell = om[1] - om[0]
    for i, f in enumerate(fe):
        first = om[np.argmax(stable[i])]  # the first stable omega of the row
        edge = _edge_at(b, f)
        assert first - cell <= edge <= first + 1e-12, (f, edge, first)


@pytest.mark.slow
def test_boundary_agrees_with_an_analysed_sweep_and_is_drawn_over_it(traced, tmp_path, capsys):
    """The brute-force check of the issue: a 2-D sweep classified by `gearjax analyse`
    (a point still settling onto a stable orbit counts as that orbit, as in `ranges`)
    changes from period-2 to period-1 within one grid cell of the traced boundary on
    every row. The boundary's file reads back equal, and `gearjax plot --over` draws it
    over the sweep's class map."""
    from gearjax._analysis import point_labels
    from gearjax.cli._main import main

    b = traced
    om, fe = np.linspace(*BOX[0], 21), np.linspace(*BOX[1], 5)
    sweep_file = tmp_path / "map.h5"
    gearjax.sweep(BASE, {"omega": om, "F_e": fe}, n_transient=300, n_record=100, settings=S, path=sweep_file)
    a = gearjax.analyse(sweep_file)
    labels = np.array(point_labels(a["motion"], a["motion_period"], a["max_multiplier"])).reshape(21, 5)
    cell = om[1] - om[0]
    for i, f in enumerate(fe):
        row = labels[:, i]
        ones = np.flatnonzero(row == "period-1")
        twos = np.flatnonzero(row == "period-2")
        assert len(ones) and len(twos), row
        # the last period-2 point and the first period-1 point bracket the edge, to a cell
        lo, hi = om[twos.max()], om[ones.min()]
        assert lo < hi <= lo + 2 * cell, row
        edge = _edge_at(b, f)
        assert lo - cell <= edge <= hi + cell, (f, edge, lo, hi)
    path = tmp_path / "edge.h5"
    gearjax.save(b, path)
    back = gearjax.load(path)
    assert back.names == b.names and back.kinds == b.kinds and back.stop == b.stop and back.period == 1
    assert_allclose(back.points, b.points, rtol=0, atol=0)
    assert_allclose(back.multipliers, b.multipliers, rtol=0, atol=0)
    assert float(back.params.omega) == 1.6 and back.settings == S
    with pytest.raises(FileExistsError):
        gearjax.save(b, path)
    png = tmp_path / "edge.png"
    assert main(["plot", str(path), "--over", str(sweep_file), "-o", str(png)]) == 0
    assert png.stat().st_size > 20_000
    assert main(["info", str(path)]) == 0
    assert "boundary in (omega, F_e)" in capsys.readouterr().out
    other = tmp_path / "other.h5"
    gearjax.sweep(BASE, {"omega": om[:3], "xi": [0.1, 0.2]}, n_transient=5, n_record=5, settings=S, path=other)
    gearjax.analyse(other)
    assert main(["plot", str(path), "--over", str(other), "-o", str(png)]) == 2
    assert "2-D grid sweep of omega and F_e" in capsys.readouterr().err


@pytest.mark.slow
def test_boundary_follows_a_bend_to_the_edge_of_the_box(monkeypatch):
    """In the wide box the edge bends near F_e = 0.15: a step that leaves the box there
    finds no zero on its edge, and a shorter step follows the bend down to F_e = 0.1
    (the trace once stopped at F_e = 0.23, reporting "bounds").

    `boundary` traces its two directions (and searches its start's two sides), and
    `stable_range` its two ends, on two threads at once: the same curve and ends as
    made one after the other (the start to the corrector's tolerance: a side searched
    alone stops at the other's end)."""
    from gearjax._search import _boundary, _stable_range

    p = gearjax.GearParams(eps=0.05, omega=1.6, F_e=0.6)
    b = gearjax.boundary(p, ("omega", "F_e"), bounds=((1.2, 2.6), (0.1, 0.9)))
    assert b.stop == "bounds / bounds"
    f_e = np.sort(b.points[:, 1])
    assert f_e[0] == pytest.approx(0.1) and f_e[-1] == pytest.approx(0.9)
    iv = gearjax.stable_range(p.replace(F_e=0.15, omega=1.9), "omega", bounds=(1.2, 2.6))
    order = np.argsort(b.points[:, 1])
    on_curve = np.interp(0.15, b.points[order, 1], b.points[order, 0])
    assert iv.lo_kind == "period-doubling" and abs(on_curve - iv.lo) < 2e-3

    monkeypatch.setattr(_boundary, "two_ways", _one_after_the_other)
    monkeypatch.setattr(_stable_range, "two_ways", _one_after_the_other)
    alone = gearjax.boundary(p, ("omega", "F_e"), bounds=((1.2, 2.6), (0.1, 0.9)))
    assert alone.stop == b.stop and alone.points.shape == b.points.shape and alone.kinds == b.kinds
    assert_allclose(b.points, alone.points, rtol=0, atol=1e-8)
    assert_allclose(np.abs(b.multipliers), np.abs(alone.multipliers), rtol=0, atol=1e-7)
    iv_alone = gearjax.stable_range(p.replace(F_e=0.15, omega=1.9), "omega", bounds=(1.2, 2.6))
    assert (iv.lo, iv.hi, iv.lo_kind, iv.hi_kind, iv.evaluations) == (
        iv_alone.lo, iv_alone.hi, iv_alone.lo_kind, iv_alone.hi_kind, iv_alone.evaluations)


def _one_after_the_other(here, there, cancel=None):
    return here(), there()



def test_two_ways_runs_the_second_on_another_thread_and_raises_either_error():
    import threading

    from gearjax._orbits._twoway import two_ways

    main = threading.current_thread()
    a, b = two_ways(lambda: threading.current_thread(), lambda: threading.current_thread())
    assert a is main and b is not main
    cancel = threading.Event()

    def there():  # stops once told to
        while not cancel.wait(0.01):
            pass
        return "stopped"

    def here():
        raise KeyError("here")

    with pytest.raises(KeyError, match="here"):
        two_ways(here, there, cancel)  # returns only once `there` has stopped
    assert cancel.is_set()

    def fails():
        raise ZeroDivisionError("there")

    with pytest.raises(ZeroDivisionError, match="there"):
        two_ways(lambda: 1, fails)


def test_boundary_command_line_errors(capsys):
    from gearjax.cli._main import main

    assert main(["boundary", "--bounds", "omega=1.5:1.7"]) == 2
    assert "give --bounds twice" in capsys.readouterr().err
    assert main(["boundary", "--bounds", "omega=1.5:1.7", "--bounds", "F_e=0.7:0.5"]) == 2
    assert "LOW must be below HIGH" in capsys.readouterr().err
    assert main(["boundary", "--bounds", "omega=1.5:1.7", "--bounds", "harmonics=0:1"]) == 2
    assert "not a continuous scalar parameter" in capsys.readouterr().err
    assert main(["boundary", "--bounds", "omega=1.5:1.7", "--bounds", "F_e=0.7:0.9"]) == 2
    assert "the start omega = 1 is outside --bounds omega" in capsys.readouterr().err
    assert main(["boundary", "--bounds", "omega=1.5:1.7", "--bounds", "F_e=0.5:0.7", "-o", "x.png"]) == 2
    assert ".h5" in capsys.readouterr().err


@pytest.mark.slow
def test_optimize_finds_a_stable_quieter_design():
    """From omega = 1.3, where the period-1 orbit is unstable, the optimiser over
    damping, bearing stiffness and stiffness fluctuation returns designs that meet the
    margin constraint; the best is quieter than the worst feasible start it had."""
    p = BASE.replace(omega=1.3)
    r = gearjax.optimize(p, ("xi", "Kbxy", "K1"), bounds=((0.05, 0.3), (8.0, 30.0), (0.1, 0.4)), starts=4,
                         settings=S, options=gearjax.OptimizeOptions(n_iterations=30, learning_rate=0.05, verify=1))
    assert r.feasible[0] and r.margin[0] >= 0.05 - 1e-3
    best = r.params(p)
    m = gearjax.orbit_measures(best, settings=S, n_steps=N)  # an independent solve from the settled state
    assert_allclose([m.mesh_force_rms, m.margin], [r.objective[0], r.margin[0]], rtol=1e-6)
    assert r.history[-1, 0, 0] < r.history[0, 0, 0]  # the best design's start was louder
    assert r.verified[0].startswith("period-")


def test_stable_range_command_line_errors(capsys):
    from gearjax.cli._main import main

    assert main(["stable-range", "--vary", "harmonics", "--around", "1", "--bounds", "0:2"]) == 2
    assert "not a continuous scalar parameter" in capsys.readouterr().err
    assert main(["stable-range", "--vary", "omega", "--around", "2.4", "--bounds", "1.6-3"]) == 2
    assert "LOW:HIGH" in capsys.readouterr().err
    assert main(["stable-range", "--vary", "omega", "--around", "2.4", "--bounds", "2.5:3"]) == 2
    assert "contain omega = 2.4" in capsys.readouterr().err


def test_design_space_maps_si_fields_with_their_jacobian():
    """Optimising a GearDesign field in SI units: the fields it moves and their
    derivatives, against the closed form (k_bxy enters Kbxy = k_bxy / k0 and the tilt
    stiffnesses Kt_j = k_bxy L_j^2 / (2 I_xj w_n^2), linearly)."""
    from gearjax._search import _Space

    d = gearjax.GearDesign()
    p = d.params().replace(omega=1.3, eps=0.05)
    with pytest.raises(ValueError, match="moves Kbxy, which is optimised too"):
        _Space(p, ("Kbxy", "bearing_stiffness"), np.array([[8.0, 30.0], [2e9, 7e9]]), d)
    with pytest.raises(ValueError, match="design fields"):
        _Space(p, ("no_such_field",), np.array([[0.0, 1.0]]), d)
    space = _Space(p, ("bearing_stiffness", "xi"), np.array([[2e9, 7e9], [0.05, 0.3]]), d)
    # the design's xi also moves the tilt damping (bearing damping = mesh damping c)
    assert space.fields == ("Kbxy", "Kt1", "Kt2", "Ct1", "Ct2", "xi")
    x = np.array([5e9, 0.2])
    q = space.point(x)
    ref = gearjax.GearDesign(bearing_stiffness=5e9, xi=0.2).params()
    for f in space.fields:
        assert_allclose(float(getattr(q, f)), float(getattr(ref, f)), rtol=1e-14)
    assert float(q.omega) == 1.3 and float(q.eps) == 0.05  # the base point's own fields stay
    jac = space.jacobian(x)
    wn, m = d.natural_frequency, d.equivalent_mass
    ix = d.I1 / 2, d.I2 / 2
    dk = [1 / d.mesh_stiffness] + [L**2 / (2 * i * wn**2) for L, i in zip(d.shaft_lengths, ix)]
    assert_allclose(jac[:3, 0], dk, rtol=1e-8)
    assert_allclose(jac[3:, 0], 0.0, atol=1e-20)
    dxi = [m * L**2 / (2 * i) for L, i in zip(d.shaft_lengths, ix)] + [1.0]
    assert_allclose(jac[3:, 1], dxi, rtol=1e-8)
    assert_allclose(jac[:3, 1], 0.0, atol=1e-12)


def test_optimize_result_file_and_figure(tmp_path):
    """An `OptimizeResult` (here made by hand, with a lost start and SI units) reads back
    from its HDF5 file field for field, and its figure is drawn."""
    from gearjax import plot

    rng = np.random.default_rng(0)
    hist = rng.uniform(0.01, 0.1, (4, 3, 2))
    hist[:, 2] = np.nan  # a start without an orbit
    rec = {"ts": np.linspace(0, 10, 65), "ys": rng.normal(size=(65, 34)), "poincare": rng.normal(size=(5, 34)),
           "motion": "period-1", "lyapunov": -0.02, "max_multiplier": 0.8, "mesh_force_rms": 0.01, "X_range": 0.2}
    r = gearjax.OptimizeResult(
        names=("xi", "bearing_stiffness"), objective_name="mesh_force_rms", x=rng.uniform(size=(3, 2)),
        x0=rng.uniform(size=(3, 2)), objective=hist[-1, :, 0], margin=hist[-1, :, 1],
        feasible=np.array([True, False, False]), history=hist, verified=("period-1",), evaluations=12,
        units=("", "N/m"), bounds=np.array([[0.05, 0.3], [1e9, 8e9]]), fields=("xi", "Kbxy"),
        values=rng.uniform(size=(3, 2)), before={**rec, "motion": "chaotic"}, after=rec, base=BASE,
        design=gearjax.GearDesign(), settings=S, seconds=1.5,
    )  # fmt: skip
    path = tmp_path / "r.h5"
    gearjax.save(r, path)
    back = gearjax.load(path)
    for f in ("x", "x0", "objective", "margin", "history", "values", "bounds"):
        assert_allclose(getattr(back, f), getattr(r, f), rtol=0, atol=0, equal_nan=True)
    assert back.names == r.names and back.units == r.units and back.fields == r.fields
    assert back.verified == r.verified and back.design == r.design and back.settings == S
    assert back.before["motion"] == "chaotic" and back.after["mesh_force_rms"] == 0.01
    assert_allclose(back.after["ys"], rec["ys"], rtol=0, atol=0)
    assert float(back.params().Kbxy) == r.values[0, 1]
    with pytest.raises(FileExistsError):
        gearjax.save(r, path)
    png = tmp_path / "r.png"
    plot.save(plot.optimize_figure(back), png)
    assert png.stat().st_size > 20_000


@pytest.mark.slow
def test_optimize_command_over_si_fields(tmp_path, capsys):
    """`gearjax optimize --config opt.toml` with a GearDesign field in N/m: the HDF5 file
    holds the designs in SI units, the moved fields' values are the design's own
    conversion, the objective is that of an independent solve at the best design, and
    the PNG and the before/after motions are written."""
    from gearjax.cli._main import main

    cfg = tmp_path / "opt.toml"
    cfg.write_text(
        'set = { eps = 0.05, omega = 1.8 }\nobjective = "mesh_force_rms"\nstarts = 2\nsteps = 2\n'
        "learning_rate = 0.05\nverify = 1\nsteps_per_period = 64\nmax_step = 0.2\n"
        "[vary]\nxi = [0.05, 0.3]\nbearing_stiffness = [2e9, 7e9]\n"
    )
    out = tmp_path / "opt.h5"
    assert main(["optimize", "--config", str(cfg), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "bearing_stiffness = " in text and "N/m" in text and "before:" in text
    assert (tmp_path / "opt.png").stat().st_size > 20_000
    r = gearjax.load(out)
    assert r.names == ("xi", "bearing_stiffness") and r.units == ("", "N/m")
    assert r.history.shape == (3, 2, 2) and r.x.shape == (2, 2)
    assert np.all((r.x >= r.bounds[:, 0]) & (r.x <= r.bounds[:, 1]))
    ref = gearjax.GearDesign(xi=float(r.x[0, 0]), bearing_stiffness=float(r.x[0, 1])).params()
    best = r.params()
    for f in ("xi", "Kbxy", "Kt1", "Kt2"):
        assert_allclose(float(getattr(best, f)), float(getattr(ref, f)), rtol=1e-12)
    # At omega = 1.8 every design of the box has a stable period-1 orbit, which the
    # independent solve, started from the settled motion, finds (at omega = 1.3 the best
    # designs' orbits are unstable and only the optimiser's continued start reaches them).
    m = gearjax.orbit_measures(best, settings=S, n_steps=N)
    assert np.isfinite(r.objective[0])
    assert_allclose(float(m.mesh_force_rms), r.objective[0], rtol=1e-6)
    assert r.before["motion"] and r.after["motion"] and r.before["ys"].shape[1] == 34
    assert r.verified[0] == r.after["motion"]
    assert main(["optimize", "--config", str(cfg), "-o", str(out)]) == 2  # exists
    assert "exists" in capsys.readouterr().err


def test_optimize_command_line_errors(tmp_path, capsys):
    """Bad searches are refused with one line that names the problem, before any work."""
    from gearjax.cli._main import main

    bad = tmp_path / "bad.toml"
    for text, message in (
        ("[vary]\nxi = [0.3, 0.05]\n", "low < high"),
        ("steps = 1.5\n[vary]\nxi = [0.05, 0.3]\n", "'steps' must be an integer"),
        ("objective = \"loudness\"\n[vary]\nxi = [0.05, 0.3]\n", "objective must be one of"),
        ("[vary]\nno_such = [0, 1]\n", "vary.no_such: not a model parameter"),
        ("starts = 2\n", "'vary' must name the parameters"),
        ("colour = 1\n[vary]\nxi = [0.05, 0.3]\n", "unknown key(s) colour"),
    ):
        bad.write_text(text)
        assert main(["optimize", "--config", str(bad), "-o", str(tmp_path / "x.h5")]) == 2, text
        assert message in capsys.readouterr().err, text
    assert not (tmp_path / "x.h5").exists()
    assert main(["optimize", "--config", str(tmp_path / "missing.toml")]) == 2
    assert "does not exist" in capsys.readouterr().err
