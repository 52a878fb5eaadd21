"""Periodic orbits, Floquet multipliers and Lyapunov exponents.

Everything here is computed from the same model and integrator as a sweep: the
stroboscopic map $P$ (the state after whole mesh periods from $\\tau = 0$) is
[`GearRK4`][]'s fixed-step integration with the default step rule
(`SolverSettings.steps`). Its derivatives come from forward-mode autodiff (`jax.jvp`)
of that integration, so the Floquet multipliers are those of the discrete map the
sweep iterates.

- [`Shooting`][]: the one shooting solver, $P^n(y) - y = 0$ with `optimistix` (Newton
  or the chord method, the linear solves by `lineax`, implicit derivatives), used by
  [`periodic_orbit`][], the analysis of sweeps and the searches of `gearjax._search`.
- [`periodic_orbit`][]: the orbit and the eigenvalues of its monodromy matrix
  $\\partial P^n/\\partial y$; [`critical_multiplier`][] the largest one, differentiable.
- [`lyapunov_exponents`][]: the first `k` Lyapunov exponents of any map, by the
  tangent dynamics with QR re-orthonormalisation after every iteration (Benettin et
  al.); [`lyapunov`][] applies it to the gear model, one iteration per mesh period.
- [`batched_map`][], [`orbits_of_batch`][], [`lyapunov_of_batch`][], [`sections_of_batch`][],
  [`locate_crossings`][]: the same for chosen points of a sweep, in the fused kernels.
"""

from ._batch import lyapunov_of_batch as lyapunov_of_batch
from ._batch import orbits_of_batch as orbits_of_batch
from ._batch import sections_of_batch as sections_of_batch
from ._batched_map import batched_map as batched_map
from ._batched_map import one_at_a_time as one_at_a_time
from ._batched_map import sharded as sharded
from ._cacheable import cacheable as cacheable
from ._cacheable import nan_on_error as nan_on_error
from ._crossings import locate_crossings as locate_crossings
from ._harmonic import TRUNCATION_TOL as TRUNCATION_TOL
from ._harmonic import HarmonicSolution as HarmonicSolution
from ._harmonic import harmonic_balance as harmonic_balance
from ._inputs import check_count as check_count
from ._inputs import check_params as check_params
from ._inputs import check_period as check_period
from ._inputs import check_settings as check_settings
from ._inputs import check_y0 as check_y0
from ._inputs import flat as flat
from ._inputs import map_points as map_points
from ._lyapunov import gear_exponents as gear_exponents
from ._lyapunov import lyapunov as lyapunov
from ._lyapunov import lyapunov_exponents as lyapunov_exponents
from ._mesh import hermite_least as hermite_least
from ._mesh import least_deflections as least_deflections
from ._mesh import mesh_measures as mesh_measures
from ._modes import Modes as Modes
from ._modes import natural_frequencies as natural_frequencies
from ._multipliers import BIFURCATION_MEANING as BIFURCATION_MEANING
from ._multipliers import BIFURCATION_NAMES as BIFURCATION_NAMES
from ._multipliers import REAL_RTOL as REAL_RTOL
from ._multipliers import bifurcation_name as bifurcation_name
from ._multipliers import bifurcation_type as bifurcation_type
from ._multipliers import critical_eig as critical_eig
from ._multipliers import critical_multiplier as critical_multiplier
from ._multipliers import is_real as is_real
from ._multipliers import order as order
from ._multipliers import sort_multipliers as sort_multipliers
from ._multipliers import sorted_eigenvalues as sorted_eigenvalues
from ._periodic import PeriodicOrbit as PeriodicOrbit
from ._periodic import periodic_orbit as periodic_orbit
from ._periodic import settle as settle
from ._run_up import ORDER_WINDOW as ORDER_WINDOW
from ._run_up import RunUp as RunUp
from ._run_up import run_up as run_up
from ._shooting import MOVED_INTO_SHOOTING as MOVED_INTO_SHOOTING
from ._shooting import Shooting as Shooting
from ._shooting import ShootingSolution as ShootingSolution
from ._shooting import check_shooting as check_shooting
