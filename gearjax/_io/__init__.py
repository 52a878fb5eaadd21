"""HDF5 files of gearjax results. The only package that imports h5py.

A sweep file's structure is fixed when it is created and its data are committed a
chunk at a time, crash-safely (`._sweep_file`, `._sweep_writer`); the other kinds are
written whole, as `<path>.part` renamed into place. ``docs/hdf5.md`` is the format.
"""

from ..errors import DamagedFile as DamagedFile
from ..errors import NotAGearjaxFile as NotAGearjaxFile
from ..errors import WriteFailed as WriteFailed
from ..errors import WriterRunning as WriterRunning
from ._analysis_file import ANALYSIS_DATASETS as ANALYSIS_DATASETS
from ._analysis_file import prepare_analysis as prepare_analysis
from ._analysis_file import read_analysis as read_analysis
from ._analysis_file import read_analysis_arrays as read_analysis_arrays
from ._analysis_file import write_analysis as write_analysis
from ._attractor_file import read_attractors as read_attractors
from ._attractor_file import read_basins as read_basins
from ._attractor_file import write_attractors as write_attractors
from ._attractor_file import write_basins as write_basins
from ._branch_file import read_branch as read_branch
from ._branch_file import read_branch_design as read_branch_design
from ._branch_file import write_branch as write_branch
from ._header import FORMAT as FORMAT
from ._header import FORMAT_VERSION as FORMAT_VERSION
from ._header import file_kind as file_kind
from ._header import git_commit as git_commit
from ._header import open_gearjax as open_gearjax
from ._header import params_from_attrs as params_from_attrs
from ._header import params_to_attrs as params_to_attrs
from ._header import provenance_attrs as provenance_attrs
from ._header import settings_from_attrs as settings_from_attrs
from ._header import settings_to_attrs as settings_to_attrs
from ._header import versions as versions
from ._kinds import describe as describe
from ._kinds import summary as summary
from ._lock import WriterLock as WriterLock
from ._lock import writer_of as writer_of
from ._merge import merge_sweep_files as merge_sweep_files
from ._module_file import module_kind as module_kind
from ._module_file import read_module as read_module
from ._module_file import write_module as write_module
from ._orbit_file import read_orbit as read_orbit
from ._orbit_file import write_orbit as write_orbit
from ._paths import check_new_output as check_new_output
from ._paths import check_output_path as check_output_path
from ._points import add_point_datasets as add_point_datasets
from ._points import read_point_dataset as read_point_dataset
from ._points import remove_point_datasets as remove_point_datasets
from ._points import write_point_dataset as write_point_dataset
from ._result_file import RECORD_ARRAYS as RECORD_ARRAYS
from ._result_file import read_boundary as read_boundary
from ._result_file import read_optimize as read_optimize
from ._result_file import read_result as read_result
from ._result_file import write_boundary as write_boundary
from ._result_file import write_optimize as write_optimize
from ._result_file import write_result as write_result
from ._space import check_space as check_space
from ._space import human_bytes as human_bytes
from ._space import sweep_file_nbytes as sweep_file_nbytes
from ._sweep_file import STATUS_NOT_RUN as STATUS_NOT_RUN
from ._sweep_file import create_sweep_file as create_sweep_file
from ._sweep_read import read_poincare as read_poincare
from ._sweep_read import read_status as read_status
from ._sweep_read import read_sweep as read_sweep
from ._sweep_read import sweep_point_params as sweep_point_params
from ._sweep_read import sweep_point_state as sweep_point_state
from ._sweep_read import verify_sweep as verify_sweep
from ._sweep_writer import SweepWriter as SweepWriter
from ._sweep_writer import verify_chunks as verify_chunks
from ._sweep_writer import write_chunk as write_chunk
