"""No entry point traces or compiles again when only parameter values change.

A second call with new values must reuse the programs of the first: JAX reports every
trace and every compilation through `jax.monitoring`, and here none may happen on the
second call. (How long the first call takes is measured in `benchmarks/latency.py`,
not here.)
"""

import collections

import jax
import numpy as np
import pytest

import gearjax

S = gearjax.SolverSettings(min_steps_per_period=32, max_step=0.5)
P = gearjax.GearParams(omega=2.4, eps=0.05)
NEW = dict(omega=2.45, F_e=0.28, xi=0.07)

TRACE = "/jax/core/compile/jaxpr_trace_duration"
COMPILE = "/jax/core/compile/backend_compile_duration"


class Events:
    def __init__(self):
        self.count = collections.Counter()
        self.on = False
        jax.monitoring.register_event_duration_secs_listener(self)

    def __call__(self, event, duration, **kwargs):
        if self.on:
            self.count[event] += 1

    def during(self, f):
        self.count.clear()
        self.on = True
        try:
            jax.block_until_ready(f())
        finally:
            self.on = False
        return {k: v for k, v in self.count.items() if k in (TRACE, COMPILE)}


@pytest.fixture(scope="module")
def events():
    return Events()


def _analyse(p):
    pts = p.replace(omega=np.array([2.0, p.omega]))
    samples, final, status = gearjax.poincare_batch(pts, np.zeros((2, 34)), 8, 8, S)
    opts = gearjax.AnalysisOptions(n_lyapunov=4, max_newton_period=2)
    return gearjax.analyse_points(pts, np.asarray(samples), np.asarray(final), np.asarray(status), settings=S,
                                  options=opts)["motion"]  # fmt: skip


CALLS = {
    "simulate": lambda p: gearjax.simulate(p, n_periods=3, settings=S).poincare,
    "poincare_batch": lambda p: gearjax.poincare_batch(p.replace(omega=np.array([2.0, p.omega])),
                                                       np.zeros((2, 34)), 2, 2, S)[0],  # fmt: skip
    "sweep": lambda p: gearjax.sweep(p, {"omega": [2.0, float(p.omega)]}, n_transient=2, n_record=2, settings=S,
                                     execution=gearjax.Execution(progress=False)).poincare,  # fmt: skip
    "periodic_orbit": lambda p: gearjax.periodic_orbit(p, settings=S).multipliers,
    "lyapunov": lambda p: gearjax.lyapunov(p, n_transient=2, n_record=2, settings=S),
    "analyse_points": _analyse,
    "stability_margin": lambda p: gearjax.stability_margin(p, settings=S),
    "grad stability_margin": lambda p: jax.grad(gearjax.stability_margin)(p, settings=S).omega,
    "orbit_measures": lambda p: gearjax.orbit_measures(p, settings=S).mesh_force_rms,
    "mesh_measures": lambda p: gearjax.mesh_measures(p, n_transient=2, n_record=2, settings=S).dynamic_factor,
    "stable_range": lambda p: gearjax.stable_range(p, "omega", bounds=(2.3, 2.6), settings=S, tol=1e-3).lo,
    "optimize": lambda p: gearjax.optimize(p, ("xi",), bounds=((0.05, 0.1),), starts=2, settings=S,
                                           options=gearjax.OptimizeOptions(n_iterations=1, verify=0, compare=False)).x,
}


# The searches compile the largest programs (tens of seconds each): behind `slow`.
SLOW = {"stable_range", "optimize", "grad stability_margin"}


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW else n for n in CALLS])
def test_new_values_do_not_retrace(name, events):
    f = CALLS[name]
    events.during(lambda: f(P))
    assert events.during(lambda: f(P.replace(**NEW))) == {}, f"{name} traced or compiled again for new values"


def test_the_listener_sees_a_retrace(events):
    """A changed static argument (the number of periods) does trace and compile again:
    the check above can fail."""
    events.during(lambda: gearjax.simulate(P, n_periods=3, settings=S).poincare)
    seen = events.during(lambda: gearjax.simulate(P, n_periods=4, settings=S).poincare)
    assert seen.get(TRACE, 0) > 0 and seen.get(COMPILE, 0) > 0
