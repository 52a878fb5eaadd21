"""The analysis of sweeps: motion classes from Poincare samples, periodic orbits and
Lyapunov exponents per point, stable ranges and located transitions; coexisting
attractors, their fractions and basins."""

from ._attractors import FAILED_LABEL as FAILED_LABEL
from ._attractors import Attractors as Attractors
from ._attractors import Basins as Basins
from ._attractors import attractors as attractors
from ._attractors import basins as basins
from ._attractors import canonical_order as canonical_order
from ._attractors import label_trajectories as label_trajectories
from ._attractors import point_attractors as point_attractors
from ._attractors import sample_ics as sample_ics
from ._classify import CHAOTIC as CHAOTIC
from ._classify import DIVERGED as DIVERGED
from ._classify import FAILED as FAILED
from ._classify import MOTION_NAMES as MOTION_NAMES
from ._classify import NOT_ANALYSED as NOT_ANALYSED
from ._classify import NOT_SETTLED as NOT_SETTLED
from ._classify import PERIODIC as PERIODIC
from ._classify import QUASI_PERIODIC as QUASI_PERIODIC
from ._classify import Classes as Classes
from ._classify import ClassifyOptions as ClassifyOptions
from ._classify import SamplePeriod as SamplePeriod
from ._classify import attractor_size as attractor_size
from ._classify import classify as classify
from ._classify import distinct_points as distinct_points
from ._classify import motion_label as motion_label
from ._classify import period as period
from ._classify import sample_period as sample_period
from ._points import AnalysisOptions as AnalysisOptions
from ._points import AnalysisResult as AnalysisResult
from ._points import analyse_points as analyse_points
from ._points import analysis_plan as analysis_plan
from ._points import analysis_tasks as analysis_tasks
from ._points import fallback_points as fallback_points
from ._points import finish_classes as finish_classes
from ._points import options_dict as options_dict
from ._points import run_task as run_task
from ._points import sample_periods as sample_periods
from ._ranges import StableRange as StableRange
from ._ranges import Transition as Transition
from ._ranges import locate_transitions as locate_transitions
from ._ranges import point_labels as point_labels
from ._ranges import stable_ranges as stable_ranges
