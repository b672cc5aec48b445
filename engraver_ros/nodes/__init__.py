"""The rclpy nodes of the emulator: thin wrappers of the core, one executable each.

Executables (``python -m engraver_ros.nodes.<name>``):

- trajectory_generator: the scenario's tool-tip reference, published ahead of sim time.
- inverse_kinematics: tip/reference -> joint_reference.
- controller: joint_reference + joint_states -> rod_forces/command.
- plant_simulator: the machine's dynamics and disturbance; the owner of sim time.
- sensor_node: the test system's instruments, read from the plant's truth topics.
- bag_recorder: records the graph's topics into a rosbag2 bag.
- foxglove_bridge: the graph live in the Foxglove app (``bringup --view``; core: ``bridge``).
- composed: the six nodes in one process, on one executor.

Support modules:

- runner: every node's main(): start-up checks, spin loop, stop sequence (NodeHooks).
- parameters: declaring parameters and checking overrides and parameter files.
- qos: the QoS profiles and run modes; reader events that report a QoS mismatch.
- topics: the topics and their types; subscriptions decoded from raw CDR.
- stamps: sim time in message headers; the gate of the stamps a reader accepts.
- readers: matched readers, publishers, acknowledgements of what a node published.
- diagnostics: a node's counters and status on /diagnostics.
- messages: conversions between the core's values and the messages.
- codec: CDR bytes of the fixed-layout messages, without rclpy's message classes.
- plant_scenario: the plant's disturbance and workpiece parameters, program run and cut.
- custom_data: the bag's custom_data from the nodes' reports (the recorder's).
"""
