"""engraver_ros: ROS 2 emulator of the hybrid engraving robot's NC control system.

The package, one line each (README.md, "Layout", says where a topic, a parameter and a
law live):

- ``core``: the numerical core, no rclpy: the machine's model, laws, plant, sensors,
  scenarios, parameter files, the workpiece and the cut.
- ``nc``: part programs: the G-code interpreter, the look-ahead planner, engraving text.
- ``nodes``: the six rclpy nodes and the Foxglove bridge, one executable each, and their
  common runtime.
- ``launcher``: ``engraver bringup``: the graph as processes, its options, run and stop.
- ``bag``: rosbag2 bags without rclpy: writing, reading, repair.
- ``analysis``: a run's metrics and figures from its bag (``engraver analyze``, ...).
- ``studies``: the studies of docs/results.md (``engraver study paper``).
- ``viz``: the machine's geometry and its markers.
- ``bridge``: the live Foxglove bridge's core, no rclpy (its node: ``nodes.foxglove_bridge``).
- ``bench``: ``engraver bench``: the core's and the graph's cost, and the platform's floor.
- ``contract``: the graph's contract, no rclpy: joints, tip joint, run modes, stamps, and
  the rule joint messages are read by.
- ``paths``: where the config files and programs are found.
- ``cli``: the ``engraver`` command.
- ``testing``: the pytest plugin (``ros_context``, ``engraver_run``).
"""

__version__ = '0.1.0'
