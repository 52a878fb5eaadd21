"""gearjax: nonlinear dynamics of spur-gear transmissions in JAX.

The 18-DOF bending-torsion-swing model of Jin et al. (2022), as written out in
``MODEL.md``: one pure JAX vector field, integrated with diffrax over whole mesh
periods, with stroboscopic (Poincare) sections taken inside the compiled graph.

Importing gearjax turns on JAX's float64 mode (``jax_enable_x64``): analysis wants
float64. Choose float32 per solve with ``SolverSettings(dtype="float32")``.
"""

import os as _os

# JAX on a CPU uses one core per device: expose every core as a host device so that
# sweeps can split their batches (has no effect if JAX was already imported).
if "xla_force_host_platform_device_count" not in _os.environ.get("XLA_FLAGS", ""):
    _n = min(_os.cpu_count() or 1, int(_os.environ.get("GEARJAX_HOST_DEVICES", "64")))
    _os.environ["XLA_FLAGS"] = (
        _os.environ.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={_n}"
    ).strip()

import jax as _jax  # noqa: E402

_jax.config.update("jax_enable_x64", True)

from ._design import (  # noqa: E402
    GearDesign as GearDesign,
    involute_contact_ratio as involute_contact_ratio,
    mesh_stiffness_harmonics as mesh_stiffness_harmonics,
    parabolic_mesh_stiffness as parabolic_mesh_stiffness,
)
from ._sweep import make_points as make_points  # noqa: E402
from ._model import (  # noqa: E402
    DESCRIPTIONS as DESCRIPTIONS,
    PARAM_NAMES as PARAM_NAMES,
    REFERENCE as REFERENCE,
    STATE_LABELS as STATE_LABELS,
    STATE_NAMES as STATE_NAMES,
    GearParams as GearParams,
    backlash as backlash,
    backlash_potential as backlash_potential,
    default_state as default_state,
    energy as energy,
    mesh_force as mesh_force,
    vector_field as vector_field,
)
from ._run import (  # noqa: E402
    SweepResult as SweepResult,
    load as load,
    resume as resume,
    sweep as sweep,
)
from ._solve import (  # noqa: E402
    RK4 as RK4,
    STATUS_NAMES as STATUS_NAMES,
    Orbit as Orbit,
    SolverSettings as SolverSettings,
    poincare_point as poincare_point,
    simulate as simulate,
)

__version__ = "0.1.0"
