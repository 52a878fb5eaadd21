"""The `gearjax` command line: one module per command."""

from ._main import build_parser as build_parser
from ._main import main as main
