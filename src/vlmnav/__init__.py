"""vlmnav: a vision-language model as the high-level planner of a robot in an unknown building.

The pipeline, one sub-package per stage (imports point inward, toward ``maps``):

``maps`` (grids, I/O) -> ``perception`` (3D to 2D, window, geodesics) ->
``candidates`` (frontiers, planning view) -> ``render`` -> ``scoring``
(VLM, offline, oracle) -> ``planner`` (decisions). ``sim``, ``bench`` and
``cli`` sit on top.
"""

from vlmnav.errors import VlmnavError
from vlmnav.settings import Settings, load_settings

__version__ = "0.1.0"

__all__ = ["Settings", "VlmnavError", "load_settings", "__version__"]
