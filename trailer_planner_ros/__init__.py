"""trailer_planner_ros: exact motion planning of a car with n trailers (singular locus too)."""

__version__ = '0.1.0'
