"""Visualization of the 5-DOF machine: world-frame geometry (numpy), ROS markers, and the
3D panel's scene drawn with matplotlib (scene: the docs' picture of the Foxglove layout)."""

from .geometry import MachineGeometry, machine_geometry

__all__ = ['MachineGeometry', 'machine_geometry']
