"""The fused CPU step: one RK4 step of a whole batch as a single compiled loop, derived
from the model's jaxpr.

XLA's CPU backend splits the RK4 step into about 130 loop fusions, each of which
writes a vector the size of the batch to memory (``docs/performance.md``). This package
generates the same step as one loop over the lanes: it traces the one-lane step
([`model_step`][]: `gearjax._rk4.phase_step` over `gearjax._model.phase_vector_field`)
with `jax.make_jaxpr`, writes the jaxpr out as scalar numba source (`._emit`), compiles
it with numba (LLVM vectorises the loop across lanes) and hands it to XLA as an FFI
custom call (`._ffi`, the checked boundary). Nothing of the physics is written here: a
change to `_model.py` changes the generated source, whose hash names the kernel, so the
cache cannot serve a stale one. The same emitter generates the tangent step (the JVP of
the step applied to `m` tangent vectors at once), which is `fused_step`'s JVP rule and
what [`tangent_step`][] runs.

Layout. A batch is cut into blocks of `W` lanes ("array of structures of arrays"):

- the state is `(blocks, 36, W)`: the 34 state entries, then $\\cos\\theta$, $\\sin\\theta$
  of the forcing phase; with `m` tangents, `(blocks, 36 (1 + m), W)`, the tangent
  rows after the state, row `36 + 36 j + i` holding entry `i` of tangent `j`;
- the constants are `(blocks, rows, W)`: the leaves of the step's arguments
  `(params, waveform_coefficients(params), cos(omega h / 2), sin(omega h / 2), h)` in
  the order `jax.tree.flatten` gives them, each leaf's per-lane elements in C order
  (a [`Layout`][]), then the lane's step count $n$.

A lane whose step count is reached (`step index >= n`) is copied unchanged, so each
point takes exactly its own number of steps whatever batch it is in.

Generated modules go to ``$GEARJAX_KERNEL_DIR`` (default
``$XDG_CACHE_HOME/gearjax/kernels``), named by the hash of their source; numba caches
their machine code beside them.
"""

from . import _ffi as _ffi
from ._check import _self_check as _self_check
from ._check import check as check
from ._check import register_checked as register_checked
from ._check import usable as usable
from ._compile import KernelUnavailable as KernelUnavailable
from ._compile import available as available
from ._compile import load as load
from ._compile import prefetch as prefetch
from ._layout import N_ROWS_STATE as N_ROWS_STATE
from ._layout import Layout as Layout
from ._layout import W as W
from ._layout import constants as constants
from ._layout import layout_for as layout_for
from ._layout import model_step as model_step
from ._layout import observed_model_step as observed_model_step
from ._layout import pack as pack
from ._layout import unpack as unpack
from ._reference import reference_observed_step as reference_observed_step
from ._reference import reference_step as reference_step
from ._reference import reference_tangent_step as reference_tangent_step
from ._source import Spec as Spec
from ._source import module_source as module_source
from ._source import step_source as step_source
from ._source import traced as traced
from ._source import traced_text as traced_text
from ._steps import fused_step as fused_step
from ._steps import fused_steps as fused_steps
from ._steps import observed_steps as observed_steps
from ._steps import tangent_step as tangent_step
from ._steps import tangent_steps as tangent_steps
