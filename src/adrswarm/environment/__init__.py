"""Real environments: obstacles, a field outline and occupancy-grid maps (docs/model.md 14).

``shapes`` (obstacle and outline specs, plane geometry), ``occupancy`` (the ROS ``map_server``
format), ``walls`` (:class:`Environment`: blocked points, the micro model's walls),
``compiled`` (a robot's step reflected off walls).
"""

from adrswarm.environment.occupancy import MapError, MapSpec, OccupancyMap, read_map
from adrswarm.environment.shapes import (
    DiscObstacle,
    Obstacle,
    Outline,
    PolygonObstacle,
    PrismObstacle,
    RectangleObstacle,
    polygon_problems,
)
from adrswarm.environment.walls import ABSORB, REFLECT, Environment

__all__ = [
    "ABSORB",
    "REFLECT",
    "DiscObstacle",
    "Environment",
    "MapError",
    "MapSpec",
    "OccupancyMap",
    "Obstacle",
    "Outline",
    "PolygonObstacle",
    "PrismObstacle",
    "RectangleObstacle",
    "polygon_problems",
    "read_map",
]
