"""Obstacle detection from one lidar sweep, the paper's ``o_t = f(z_t)``: the scan's returns
(known walls removed) as world-frame circles and oriented boxes for the virtual twin.

Steps, one module each: ``segment`` (valid returns, breakpoints, walls, concave seams), ``fit``
(circle and box per cluster), ``merge`` (rejoin what an occluder cut, cut what covers free
space), ``detect`` (the :class:`Perception` that runs them, occlusion flags, the output).
docs/ARCHITECTURE.md lists the pipeline and its known limits.
"""

from twinnav.twin.perception.config import DetectedObstacle, PerceptionConfig
from twinnav.twin.perception.detect import Perception

__all__ = ["DetectedObstacle", "Perception", "PerceptionConfig"]
