"""Visualization of the 5-DOF machine: world-frame geometry (numpy) and ROS markers."""

from .geometry import MachineGeometry, machine_geometry

__all__ = ['MachineGeometry', 'machine_geometry']
