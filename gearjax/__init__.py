"""gearjax: nonlinear dynamics of spur-gear transmissions in JAX.

The 18-DOF bending-torsion-swing model of Jin et al. (2022), as written out in
``MODEL.md``: one pure JAX vector field, integrated with diffrax over whole mesh
periods, with stroboscopic (Poincare) sections taken inside the compiled graph.

Importing gearjax turns on JAX's float64 mode (``jax_enable_x64``): analysis wants
float64. Choose float32 per solve with ``SolverSettings(dtype="float32")``.
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)

from ._design import (  # noqa: E402
    GearDesign as GearDesign,
    involute_contact_ratio as involute_contact_ratio,
    mesh_stiffness_harmonics as mesh_stiffness_harmonics,
    parabolic_mesh_stiffness as parabolic_mesh_stiffness,
)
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
from ._solve import (  # noqa: E402
    RK4 as RK4,
    STATUS_NAMES as STATUS_NAMES,
    Orbit as Orbit,
    SolverSettings as SolverSettings,
    poincare_point as poincare_point,
    simulate as simulate,
)

__version__ = "0.1.0"
