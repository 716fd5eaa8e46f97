"""trailer_planner_ros: exact motion planning of a car with n trailers through the singular locus."""

__version__ = '0.1.0'
