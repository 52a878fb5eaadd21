"""gearjax: nonlinear dynamics of spur-gear transmissions in JAX.

The 18-DOF bending-torsion-swing model of Jin et al. (2022), as written out in
``MODEL.md``: one pure JAX vector field, integrated with diffrax over whole mesh
periods, with stroboscopic (Poincare) sections taken inside the compiled graph.

What importing gearjax changes in JAX:

- float64: it turns on `jax_enable_x64` (analysis wants float64); choose float32 per
  solve with `SolverSettings(dtype="float32")`.
- host devices: JAX on a CPU uses one core per device, so gearjax adds
  `--xla_force_host_platform_device_count=N` (N = the number of cores, at most
  `$GEARJAX_HOST_DEVICES`, default 64) to `XLA_FLAGS`, so that sweeps can split
  their batches over the cores. A device count already in the user's `XLA_FLAGS` is
  kept as it is, and the user's other flags are kept too; `GEARJAX_HOST_DEVICES=0`
  turns this off (JAX's default: one CPU device). The flag has no effect if JAX's
  CPU backend started before gearjax was imported.
- the compilation cache: it switches on JAX's persistent compilation cache in
  `$GEARJAX_CACHE_DIR/jax` (default `~/.cache/gearjax/jax`), unless one is set already
  (`JAX_COMPILATION_CACHE_DIR`); `GEARJAX_NO_CACHE=1` leaves it off. A new process then
  loads the programs an earlier one compiled.
"""

import os as _os


def _host_device_flags() -> None:
    flags = _os.environ.get("XLA_FLAGS", "")
    if "xla_force_host_platform_device_count" in flags:
        return  # the user's own choice
    try:
        limit = int(_os.environ.get("GEARJAX_HOST_DEVICES", "64"))
    except ValueError:
        raise ValueError(
            f"GEARJAX_HOST_DEVICES must be an integer, got {_os.environ['GEARJAX_HOST_DEVICES']!r}"
        ) from None
    if limit <= 0:
        return
    n = min(_os.cpu_count() or 1, limit)
    _os.environ["XLA_FLAGS"] = (flags + f" --xla_force_host_platform_device_count={n}").strip()


_host_device_flags()

import jax as _jax  # noqa: E402

_jax.config.update("jax_enable_x64", True)

from ._cache import enable_compilation_cache as _enable_compilation_cache  # noqa: E402

_enable_compilation_cache()

from ._analysis import MOTION_NAMES as MOTION_NAMES  # noqa: E402
from ._analysis import AnalysisOptions as AnalysisOptions
from ._analysis import ClassifyOptions as ClassifyOptions
from ._analysis import StableRange as StableRange  # noqa: E402
from ._analysis import Transition as Transition
from ._analysis import analyse_points as analyse_points
from ._analysis import classify as classify
from ._analysis import distinct_points as distinct_points
from ._analysis import locate_transitions as locate_transitions
from ._analysis import motion_label as motion_label
from ._analysis import period as period
from ._analysis import sample_period as sample_period
from ._analysis import stable_ranges as stable_ranges
from ._design import GearDesign as GearDesign  # noqa: E402
from ._design import involute_contact_ratio as involute_contact_ratio
from ._design import mesh_stiffness_harmonics as mesh_stiffness_harmonics
from ._design import parabolic_mesh_stiffness as parabolic_mesh_stiffness
from ._integrate import RESULTS as RESULTS  # noqa: E402
from ._integrate import RK4 as RK4
from ._integrate import STATUS_CODES as STATUS_CODES
from ._integrate import STATUS_NAMES as STATUS_NAMES
from ._integrate import STATUS_NOT_RUN as STATUS_NOT_RUN
from ._integrate import FusedGearRK4 as FusedGearRK4
from ._integrate import GearRK4 as GearRK4
from ._integrate import Orbit as Orbit
from ._integrate import SolverSettings as SolverSettings
from ._integrate import poincare_batch as poincare_batch
from ._integrate import poincare_point as poincare_point
from ._integrate import resolve_kernel as resolve_kernel
from ._integrate import simulate as simulate
from ._integrate import status_code as status_code
from ._integrate import status_result as status_result
from ._integrate import tangent_period as tangent_period
from ._model import DESCRIPTIONS as DESCRIPTIONS  # noqa: E402
from ._model import MODELS as MODELS
from ._model import PARAM_NAMES as PARAM_NAMES
from ._model import REFERENCE as REFERENCE
from ._model import STATE_LABELS as STATE_LABELS
from ._model import STATE_NAMES as STATE_NAMES
from ._model import GearParams as GearParams
from ._model import backlash as backlash
from ._model import backlash_potential as backlash_potential
from ._model import default_state as default_state
from ._model import energy as energy
from ._model import mesh_deflection as mesh_deflection
from ._model import mesh_force as mesh_force
from ._model import vector_field as vector_field
from ._orbits import BIFURCATION_NAMES as BIFURCATION_NAMES  # noqa: E402
from ._orbits import PeriodicOrbit as PeriodicOrbit
from ._orbits import lyapunov as lyapunov
from ._orbits import lyapunov_exponents as lyapunov_exponents
from ._orbits import periodic_orbit as periodic_orbit
from ._orbits import settle as settle
from ._presets import PRESETS as PRESETS  # noqa: E402
from ._presets import Calibration as Calibration
from ._presets import Preset as Preset
from ._presets import Regime as Regime
from ._presets import preset as preset
from ._search import OBJECTIVES as OBJECTIVES  # noqa: E402
from ._search import Boundary as Boundary
from ._search import OptimizeResult as OptimizeResult
from ._search import OrbitMeasures as OrbitMeasures
from ._search import StableInterval as StableInterval
from ._search import boundary as boundary
from ._search import mesh_force_rms as mesh_force_rms
from ._search import optimize as optimize
from ._search import orbit_measures as orbit_measures
from ._search import poincare_samples as poincare_samples
from ._search import separation_fraction as separation_fraction
from ._search import stability_margin as stability_margin
from ._search import stable_range as stable_range
from ._search import steps_per_period as steps_per_period
from ._search import transmission_error_rms as transmission_error_rms
from ._sweep import AnalysisResult as AnalysisResult  # noqa: E402
from ._sweep import RangesResult as RangesResult
from ._sweep import SweepResult as SweepResult
from ._sweep import SweepSpec as SweepSpec
from ._sweep import analyse as analyse
from ._sweep import load as load
from ._sweep import make_points as make_points
from ._sweep import merge as merge
from ._sweep import ranges as ranges
from ._sweep import read_analysis as read_analysis
from ._sweep import resume as resume
from ._sweep import sweep as sweep
from ._version import __version__ as __version__  # noqa: E402
from .errors import DamagedFile as DamagedFile  # noqa: E402
from .errors import NotAGearjaxFile as NotAGearjaxFile
from .errors import WriteFailed as WriteFailed
from .errors import WriterRunning as WriterRunning
