"""Footfall global path planner: OMPL planning in SE2, published over Zenoh."""

__version__ = "0.1.0"
