"""Parameter sweeps: the run description ([`SweepSpec`][]), points and chunks, Dask,
`sweep`/`resume`/`merge`/`load`/`analyse`/`ranges` and their results."""

from ._analyse import AttractorFractions as AttractorFractions
from ._analyse import analyse as analyse
from ._analyse import attractor_fractions as attractor_fractions
from ._analyse import ranges as ranges
from ._analyse import read_analysis as read_analysis
from ._analyse import read_analysis_or_none as read_analysis_or_none
from ._chunks import SweepPoints as SweepPoints
from ._chunks import make_points as make_points
from ._files import load as load
from ._files import load_sweep as load_sweep
from ._files import merge as merge
from ._files import read_result as read_result
from ._files import save as save
from ._host import check_size as check_size
from ._initial import initial_conditions as initial_conditions
from ._result import AnalysisResult as AnalysisResult
from ._result import RangesResult as RangesResult
from ._result import SweepResult as SweepResult
from ._run import resume as resume
from ._run import sweep as sweep
from ._spec import SweepSpec as SweepSpec
