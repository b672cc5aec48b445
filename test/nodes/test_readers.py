"""The other end of a node's topics: which publishers a draining node still waits for."""

from __future__ import annotations

from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from engraver_ros.nodes.readers import has_publisher
from engraver_ros.testing import RosContext

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def test_a_publisher_spun_with_the_drainer_counts_until_its_samples_are_acknowledged(
        ros_context: RosContext) -> None:
    """A drain's test for writers that may still send: a node on the drainer's own executor
    (a composed process) stops counting once every sample it wrote is acknowledged; a
    publisher of another participant (another process) counts while it is there."""
    drainer, local = ros_context.node('drainer'), ros_context.node('local')
    received: list[JointState] = []
    drainer.create_subscription(JointState, '/x', received.append, RELIABLE)
    publisher = local.create_publisher(JointState, '/x', RELIABLE)
    assert ros_context.spin_until(lambda: publisher.get_subscription_count() == 1)
    publisher.publish(JointState(name=['rod_1'], position=[0.5]))
    assert ros_context.spin_until(lambda: len(received) == 1)
    assert ros_context.spin_until(lambda: not has_publisher(drainer, ['/x']))
    assert drainer.count_publishers('/x') == 1  # still on the graph: only settled

    other = RosContext(ros_context.domain_id)  # a participant of its own, as a process
    try:
        remote = other.node('remote')
        remote.create_publisher(JointState, '/x', RELIABLE)
        assert ros_context.spin_until(lambda: drainer.count_publishers('/x') == 2)
        assert has_publisher(drainer, ['x'])  # a relative name resolves as the node's
        assert not has_publisher(drainer, ['/y'])
    finally:
        other.close()
    assert ros_context.spin_until(lambda: not has_publisher(drainer, ['/x']))
