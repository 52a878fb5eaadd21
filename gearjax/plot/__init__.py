"""Figures of gearjax results (matplotlib, `Agg` backend; the only package that imports it).

Conventions follow Jin et al. (2022): `x1` is the dimensionless displacement `X`
along the line of action, `x2` its velocity `X'`, `t` the dimensionless time. The
figures of sweeps take a [`gearjax.SweepResult`][] (`gearjax.load(path)`) and an
[`gearjax.AnalysisResult`][] (`gearjax.read_analysis(path)`).
"""

from ._attractors import attractor_continuation_figure as attractor_continuation_figure
from ._attractors import attractors_figure as attractors_figure
from ._attractors import basin_figure as basin_figure
from ._attractors import fractions_figure as fractions_figure
from ._attractors import impact_map_figure as impact_map_figure
from ._attractors import sweep_attractors_figure as sweep_attractors_figure
from ._bifurcation import bifurcation_figure as bifurcation_figure
from ._bifurcation import classified_bifurcation_figure as classified_bifurcation_figure
from ._boundary import boundary_figure as boundary_figure
from ._boundary import curve_figure as curve_figure
from ._branch import branch_figure as branch_figure
from ._branch import harmonic_response_figure as harmonic_response_figure
from ._labels import QUANTITY_LABELS as QUANTITY_LABELS
from ._labels import param_label as param_label
from ._labels import save as save
from ._maps import class_map_figure as class_map_figure
from ._maps import map_figure as map_figure
from ._maps import sample_map_figure as sample_map_figure
from ._mesh import campbell_figure as campbell_figure
from ._mesh import dynamic_factor_figure as dynamic_factor_figure
from ._mesh import order_map_figure as order_map_figure
from ._mesh import regime_map_figure as regime_map_figure
from ._mesh import waterfall_figure as waterfall_figure
from ._optimize import optimize_figure as optimize_figure
from ._orbit import orbit_figure as orbit_figure
from ._orbit import poincare_clusters as poincare_clusters
from ._orbit import spectrum as spectrum
from ._sweep_figure import sweep_figure as sweep_figure
from ._sweep_figure import sweep_quantity as sweep_quantity
