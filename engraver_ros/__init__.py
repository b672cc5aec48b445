"""engraver_ros: ROS 2 emulator of the hybrid engraving robot's NC control system."""

__version__ = '0.1.0'
