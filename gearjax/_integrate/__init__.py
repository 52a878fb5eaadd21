"""Integration over whole mesh periods and the stroboscopic (Poincare) section.

Two integrators share one interface, [`SolverSettings`][]:

- `"rk4"` (the default): the classical fourth-order Runge-Kutta method, written to
  diffrax's solver interface as [`RK4`][] with its four stages unrolled, driven with a
  whole number of steps per mesh period. The step follows the point's own period:
  $n = \\max(n_\\min, \\lceil T / h_\\max \\rceil)$ steps of $T / n$, with
  $T = 2\\pi/\\omega$, so a sweep over `omega` is equally accurate at both ends, and the
  Poincare samples fall exactly on step boundaries. Each period is integrated in its
  own local time $[\\tau_0, \\tau_0 + T]$ (the equations are $T$-periodic in time), which
  keeps the forcing phase accurate in float32 over thousands of periods.
- `"adaptive"`: diffrax's `Dopri8` with a PID step-size controller, landing exactly on
  the period boundaries. Slower; for exact backlash (`eps = 0`) and for references.

With `"rk4"`, a batch is stepped by one of two diffrax solvers with the same
arithmetic: [`FusedGearRK4`][], whose step is one compiled CPU loop over the batch
(`gearjax._kernel`, generated from the model's jaxpr; the default on a CPU), or
[`GearRK4`][], the step as JAX operations (GPUs, and `SolverSettings(kernel="jax")`).
[`resolve_kernel`][] is the one place that decides which. [`simulate`][] (one point,
dense output) always uses `GearRK4`. Both take their RK4 step from `gearjax._rk4`.

Per-point outcomes are [`RESULTS`][] (diffrax's, extended); batched results and files
hold them as small integer codes ([`STATUS_CODES`][]).

diffrax (half a second to import) is loaded only with what is written to its
interfaces: the solver classes (`_solvers`) and the enumeration of outcomes
(`_outcomes`), which gearjax loads on first use; the integrations call the step
(`_step`) directly.
"""

from ._lanes import FusedBatch as FusedBatch
from ._lanes import fused_batch as fused_batch
from ._lanes import pad_lanes as pad_lanes
from ._mesh import CONTACT_REGIMES as CONTACT_REGIMES
from ._mesh import MESH_ORDERS as MESH_ORDERS
from ._mesh import SWEEP_DATASETS as SWEEP_DATASETS
from ._mesh import SWEEP_FIELDS as SWEEP_FIELDS
from ._mesh import MeshMeasures as MeshMeasures
from ._mesh import empty_columns as empty_columns
from ._mesh import sweep_columns as sweep_columns
from ._period_map import KernelMap as KernelMap
from ._period_map import PeriodMap as PeriodMap
from ._period_map import StaticMap as StaticMap
from ._period_map import Tangents as Tangents
from ._period_map import map_periods as map_periods
from ._period_map import period_map as period_map
from ._period_map import period_steps as period_steps
from ._period_map import step_size as step_size
from ._period_map import tangent_period as tangent_period
from ._section import Section as Section
from ._section import poincare_batch as poincare_batch
from ._section import poincare_point as poincare_point
from ._settings import TANGENT_GROUP as TANGENT_GROUP
from ._settings import SolverSettings as SolverSettings
from ._settings import check_count as check_count
from ._settings import check_state as check_state
from ._settings import kernel_layout as kernel_layout
from ._settings import resolve_kernel as resolve_kernel
from ._settings import step_plan as step_plan
from ._settings import tangent_group as tangent_group
from ._settings import with_model as with_model
from ._simulate import Orbit as Orbit
from ._simulate import simulate as simulate
from ._status import STATUS_DIVERGED as STATUS_DIVERGED
from ._status import STATUS_MAX_STEPS as STATUS_MAX_STEPS
from ._status import STATUS_NAMES as STATUS_NAMES
from ._status import STATUS_NONFINITE as STATUS_NONFINITE
from ._status import STATUS_NOT_RUN as STATUS_NOT_RUN
from ._status import STATUS_OK as STATUS_OK
from ._status import STATUS_SHORT_NAMES as STATUS_SHORT_NAMES
from ._status import STATUS_SOLVER_FAILED as STATUS_SOLVER_FAILED
from ._status import update_status as update_status
from ._step import gear_rk4_step as gear_rk4_step
from ._step import phase_state as phase_state

