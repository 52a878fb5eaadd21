"""gearjax: nonlinear dynamics of spur-gear transmissions in JAX.

The 18-DOF bending-torsion-swing model of Jin et al. (2022), as written out in
the model page (``docs/model.md``): one pure JAX vector field, integrated with diffrax over whole mesh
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

Importing gearjax is quick: the names below are loaded on first use (PEP 562), so
`import gearjax` costs a few milliseconds and the first `gearjax.<name>` imports
JAX and the part of gearjax that defines it. The settings above are made at import
all the same: float64 and the device count through JAX's environment variables
when JAX is not imported yet (`JAX_ENABLE_X64`, `XLA_FLAGS`, read when JAX starts),
directly when it is; the compilation cache when gearjax's numerical modules load.
"""

import os as _os
import sys as _sys
from typing import TYPE_CHECKING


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


def _float64() -> None:
    """float64 in JAX: set now where JAX is loaded, else when it starts."""
    if "jax" in _sys.modules:
        _sys.modules["jax"].config.update("jax_enable_x64", True)
    else:
        _os.environ["JAX_ENABLE_X64"] = "1"


_host_device_flags()
_float64()

from ._version import __version__ as __version__  # noqa: E402

#: Where each public name is defined (loaded on first use).
_EXPORTS: dict[str, str] = {
    "MOTION_NAMES": "._analysis",
    "APPROACH_NAMES": "._analysis",
    "Attractors": "._analysis",
    "ATTRACTOR_EVENTS": "._analysis",
    "AttractorContinuation": "._analysis",
    "AttractorEvent": "._analysis",
    "attractor_continuation": "._analysis",
    "Basins": "._analysis",
    "attractors": "._analysis",
    "basins": "._analysis",
    "AnalysisOptions": "._analysis",
    "ClassifyOptions": "._analysis",
    "StableRange": "._analysis",
    "Transition": "._analysis",
    "analyse_points": "._analysis",
    "classify": "._analysis",
    "distinct_points": "._analysis",
    "locate_transitions": "._analysis",
    "locate_grazings": "._analysis",
    "motion_label": "._analysis",
    "period": "._analysis",
    "sample_period": "._analysis",
    "SamplePeriod": "._analysis",
    "Classes": "._analysis",
    "stable_ranges": "._analysis",
    "GearDesign": "._design",
    "natural_frequencies": "._orbits",
    "Modes": "._orbits",
    "run_up": "._orbits",
    "RunUp": "._orbits",
    "iso_dynamic_factor": "._iso",
    "IsoDynamicFactor": "._iso",
    "ISO_REGIMES": "._iso",
    "involute_contact_ratio": "._design",
    "mesh_stiffness_harmonics": "._design",
    "StiffnessHarmonics": "._design",
    "parabolic_mesh_stiffness": "._design",
    "RESULTS": "._integrate._outcomes",
    "RK4": "._integrate._solvers",
    "STATUS_CODES": "._integrate._outcomes",
    "STATUS_NAMES": "._integrate",
    "STATUS_NOT_RUN": "._integrate",
    "FusedGearRK4": "._integrate._solvers",
    "GearRK4": "._integrate._solvers",
    "Orbit": "._integrate",
    "CONTACT_REGIMES": "._integrate",
    "MESH_ORDERS": "._integrate",
    "MeshMeasures": "._integrate",
    "Section": "._integrate",
    "SolverSettings": "._integrate",
    "poincare_batch": "._integrate",
    "poincare_point": "._integrate",
    "resolve_kernel": "._integrate",
    "simulate": "._integrate",
    "status_code": "._integrate._outcomes",
    "status_result": "._integrate._outcomes",
    "tangent_period": "._integrate",
    "Tangents": "._integrate",
    "DESCRIPTIONS": "._model",
    "MODELS": "._model",
    "PAPER_VARIANTS": "._model",
    "PAPER_CONTACT_RATIO": "._model",
    "PaperVariant": "._model",
    "backlash_slope": "._model",
    "PARAM_NAMES": "._model",
    "REFERENCE": "._model",
    "STATE_LABELS": "._model",
    "CHART_COMPONENTS": "._model",
    "STATE_NAMES": "._model",
    "GearParams": "._model",
    "backlash": "._model",
    "backlash_potential": "._model",
    "default_state": "._model",
    "energy": "._model",
    "mesh_deflection": "._model",
    "mesh_force": "._model",
    "vector_field": "._model",
    "BIFURCATION_NAMES": "._orbits",
    "PeriodicOrbit": "._orbits",
    "HarmonicSolution": "._orbits",
    "TRUNCATION_TOL": "._orbits",
    "harmonic_balance": "._orbits",
    "Shooting": "._orbits",
    "lyapunov": "._orbits",
    "lyapunov_exponents": "._orbits",
    "periodic_orbit": "._orbits",
    "mesh_measures": "._orbits",
    "settle": "._orbits",
    "PRESETS": "._presets",
    "Calibration": "._presets",
    "Preset": "._presets",
    "Regime": "._presets",
    "preset": "._presets",
    "OBJECTIVES": "._search",
    "Boundary": "._search",
    "Branch": "._search",
    "BifurcationCurve": "._search",
    "CURVE_KINDS": "._search",
    "CURVE_SPECIAL_NAMES": "._search",
    "CurveSpecialPoint": "._search",
    "bifurcation_curve": "._search",
    "bifurcation_value": "._search",
    "SpecialPoint": "._search",
    "continuation": "._search",
    "OptimizeOptions": "._search",
    "OptimizeResult": "._search",
    "OrbitMeasures": "._search",
    "boundary": "._search",
    "mesh_force_rms": "._search",
    "optimize": "._search",
    "orbit_measures": "._search",
    "poincare_samples": "._search",
    "separated_fraction": "._search",
    "stability_margin": "._search",
    "stable_range": "._search",
    "steps_per_period": "._search",
    "dte_rms": "._search",
    "AnalysisResult": "._sweep",
    "AttractorFractions": "._sweep",
    "RangesResult": "._sweep",
    "SweepResult": "._sweep",
    "SweepSpec": "._sweep",
    "analyse": "._sweep",
    "attractor_fractions": "._sweep",
    "load": "._sweep",
    "make_points": "._sweep",
    "SweepPoints": "._sweep",
    "merge": "._sweep",
    "save": "._sweep",
    "ranges": "._sweep",
    "read_analysis": "._sweep",
    "resume": "._sweep",
    "sweep": "._sweep",
    "Execution": "._options",
    "Output": "._options",
    "Points": "._options",
    "DamagedFile": ".errors",
    "NotAnalysed": ".errors",
    "NotAGearjaxFile": ".errors",
    "WriteFailed": ".errors",
    "WriterRunning": ".errors",
}
_SUBMODULES = ("cli", "errors", "plot")

# Old names of public classes, kept for one release (docs/vocabulary.md): old -> new.
_RENAMED: dict[str, str] = {"StableInterval": "StableRange", "transmission_error_rms": "dte_rms",
                             "separation_fraction": "separated_fraction"}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        import importlib

        value = getattr(importlib.import_module(_EXPORTS[name], __name__), name)
        # The file layer (h5py, the result kinds) loads when a result is first saved or
        # loaded (`gearjax._results`), not with every name.
        globals()[name] = value  # later lookups skip this function
        return value
    if name in _SUBMODULES:
        import importlib

        return importlib.import_module(f".{name}", __name__)
    if name in _RENAMED:
        import warnings

        new = _RENAMED[name]
        warnings.warn(f"gearjax.{name} is now gearjax.{new}; the old name will be removed in the next release "
                      "(docs/vocabulary.md)", DeprecationWarning, stacklevel=2)  # fmt: skip
        return __getattr__(new)
    raise AttributeError(f"module 'gearjax' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS) | set(_SUBMODULES))


if TYPE_CHECKING:  # what static tools (type checkers, IDEs) see
    from ._analysis import APPROACH_NAMES as APPROACH_NAMES
    from ._analysis import ATTRACTOR_EVENTS as ATTRACTOR_EVENTS
    from ._analysis import MOTION_NAMES as MOTION_NAMES
    from ._analysis import AnalysisOptions as AnalysisOptions
    from ._analysis import AttractorContinuation as AttractorContinuation
    from ._analysis import AttractorEvent as AttractorEvent
    from ._analysis import Attractors as Attractors
    from ._analysis import Basins as Basins
    from ._analysis import Classes as Classes
    from ._analysis import ClassifyOptions as ClassifyOptions
    from ._analysis import SamplePeriod as SamplePeriod
    from ._analysis import StableRange as StableRange
    from ._analysis import Transition as Transition
    from ._analysis import analyse_points as analyse_points
    from ._analysis import attractor_continuation as attractor_continuation
    from ._analysis import attractors as attractors
    from ._analysis import basins as basins
    from ._analysis import classify as classify
    from ._analysis import distinct_points as distinct_points
    from ._analysis import locate_grazings as locate_grazings
    from ._analysis import locate_transitions as locate_transitions
    from ._analysis import motion_label as motion_label
    from ._analysis import period as period
    from ._analysis import sample_period as sample_period
    from ._analysis import stable_ranges as stable_ranges
    from ._design import GearDesign as GearDesign
    from ._design import StiffnessHarmonics as StiffnessHarmonics
    from ._design import involute_contact_ratio as involute_contact_ratio
    from ._design import mesh_stiffness_harmonics as mesh_stiffness_harmonics
    from ._design import parabolic_mesh_stiffness as parabolic_mesh_stiffness
    from ._integrate import CONTACT_REGIMES as CONTACT_REGIMES
    from ._integrate import MESH_ORDERS as MESH_ORDERS
    from ._integrate import STATUS_NAMES as STATUS_NAMES
    from ._integrate import STATUS_NOT_RUN as STATUS_NOT_RUN
    from ._integrate import MeshMeasures as MeshMeasures
    from ._integrate import Orbit as Orbit
    from ._integrate import Section as Section
    from ._integrate import SolverSettings as SolverSettings
    from ._integrate import Tangents as Tangents
    from ._integrate import poincare_batch as poincare_batch
    from ._integrate import poincare_point as poincare_point
    from ._integrate import resolve_kernel as resolve_kernel
    from ._integrate import simulate as simulate
    from ._integrate import tangent_period as tangent_period
    from ._integrate._outcomes import RESULTS as RESULTS
    from ._integrate._outcomes import STATUS_CODES as STATUS_CODES
    from ._integrate._outcomes import status_code as status_code
    from ._integrate._outcomes import status_result as status_result
    from ._integrate._solvers import RK4 as RK4
    from ._integrate._solvers import FusedGearRK4 as FusedGearRK4
    from ._integrate._solvers import GearRK4 as GearRK4
    from ._iso import ISO_REGIMES as ISO_REGIMES
    from ._iso import IsoDynamicFactor as IsoDynamicFactor
    from ._iso import iso_dynamic_factor as iso_dynamic_factor
    from ._model import CHART_COMPONENTS as CHART_COMPONENTS
    from ._model import DESCRIPTIONS as DESCRIPTIONS
    from ._model import MODELS as MODELS
    from ._model import PAPER_CONTACT_RATIO as PAPER_CONTACT_RATIO
    from ._model import PAPER_VARIANTS as PAPER_VARIANTS
    from ._model import PARAM_NAMES as PARAM_NAMES
    from ._model import REFERENCE as REFERENCE
    from ._model import STATE_LABELS as STATE_LABELS
    from ._model import STATE_NAMES as STATE_NAMES
    from ._model import GearParams as GearParams
    from ._model import PaperVariant as PaperVariant
    from ._model import backlash as backlash
    from ._model import backlash_potential as backlash_potential
    from ._model import backlash_slope as backlash_slope
    from ._model import default_state as default_state
    from ._model import energy as energy
    from ._model import mesh_deflection as mesh_deflection
    from ._model import mesh_force as mesh_force
    from ._model import vector_field as vector_field
    from ._options import Execution as Execution
    from ._options import Output as Output
    from ._options import Points as Points
    from ._orbits import BIFURCATION_NAMES as BIFURCATION_NAMES
    from ._orbits import TRUNCATION_TOL as TRUNCATION_TOL
    from ._orbits import HarmonicSolution as HarmonicSolution
    from ._orbits import Modes as Modes
    from ._orbits import PeriodicOrbit as PeriodicOrbit
    from ._orbits import RunUp as RunUp
    from ._orbits import Shooting as Shooting
    from ._orbits import harmonic_balance as harmonic_balance
    from ._orbits import lyapunov as lyapunov
    from ._orbits import lyapunov_exponents as lyapunov_exponents
    from ._orbits import mesh_measures as mesh_measures
    from ._orbits import natural_frequencies as natural_frequencies
    from ._orbits import periodic_orbit as periodic_orbit
    from ._orbits import run_up as run_up
    from ._orbits import settle as settle
    from ._presets import PRESETS as PRESETS
    from ._presets import Calibration as Calibration
    from ._presets import Preset as Preset
    from ._presets import Regime as Regime
    from ._presets import preset as preset
    from ._search import CURVE_KINDS as CURVE_KINDS
    from ._search import CURVE_SPECIAL_NAMES as CURVE_SPECIAL_NAMES
    from ._search import OBJECTIVES as OBJECTIVES
    from ._search import BifurcationCurve as BifurcationCurve
    from ._search import Boundary as Boundary
    from ._search import Branch as Branch
    from ._search import CurveSpecialPoint as CurveSpecialPoint
    from ._search import OptimizeOptions as OptimizeOptions
    from ._search import OptimizeResult as OptimizeResult
    from ._search import OrbitMeasures as OrbitMeasures
    from ._search import SpecialPoint as SpecialPoint
    from ._search import bifurcation_curve as bifurcation_curve
    from ._search import bifurcation_value as bifurcation_value
    from ._search import boundary as boundary
    from ._search import continuation as continuation
    from ._search import dte_rms as dte_rms
    from ._search import mesh_force_rms as mesh_force_rms
    from ._search import optimize as optimize
    from ._search import orbit_measures as orbit_measures
    from ._search import poincare_samples as poincare_samples
    from ._search import separated_fraction as separated_fraction
    from ._search import stability_margin as stability_margin
    from ._search import stable_range as stable_range
    from ._search import steps_per_period as steps_per_period
    from ._sweep import AnalysisResult as AnalysisResult
    from ._sweep import AttractorFractions as AttractorFractions
    from ._sweep import RangesResult as RangesResult
    from ._sweep import SweepPoints as SweepPoints
    from ._sweep import SweepResult as SweepResult
    from ._sweep import SweepSpec as SweepSpec
    from ._sweep import analyse as analyse
    from ._sweep import attractor_fractions as attractor_fractions
    from ._sweep import load as load
    from ._sweep import make_points as make_points
    from ._sweep import merge as merge
    from ._sweep import ranges as ranges
    from ._sweep import read_analysis as read_analysis
    from ._sweep import resume as resume
    from ._sweep import save as save
    from ._sweep import sweep as sweep
    from .errors import DamagedFile as DamagedFile
    from .errors import NotAGearjaxFile as NotAGearjaxFile
    from .errors import NotAnalysed as NotAnalysed
    from .errors import WriteFailed as WriteFailed
    from .errors import WriterRunning as WriterRunning
