"""
TF from the generator: /tf map -> base_link equals the truth odometry pose at every truth stamp,
and the latched /tf_static base_link -> imu_link is the identity.

tf2_msgs is not in the PyPI ROS wheels: ``tools/build_tf2_msgs.sh VENV`` (run by both README
Quick start lines) builds it into the venv.  Without it this test fails and says so.
"""

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile
from sensor_msgs.msg import Imu

from ros_helpers import graph, params, wait_for, write_scenario
from trajgen_ros.core.generate import generate
from trajgen_ros.config import load_scenario
from trajgen_ros.io import messages as m
from trajgen_ros.ros.generator import GeneratorNode

try:
    from tf2_msgs.msg import TFMessage
except ImportError:  # pragma: no cover - the Quick start lines build it
    TFMessage = None


class TfListener:
    def __init__(self, ctx):
        import rclpy
        self.node = rclpy.create_node("tf_listener", context=ctx)
        self.dynamic, self.static = {}, []
        self.node.create_subscription(TFMessage, "/tf", self._on_tf, QoSProfile(depth=1000))
        # a data-topic subscription, so that the generator's wait_for_subscriptions holds it
        # until this node is discovered (then its 0.3 s settle lets /tf match as well)
        self.node.create_subscription(Imu, "imu/data_raw", lambda msg: None, QoSProfile(depth=10))
        self.node.create_subscription(TFMessage, "/tf_static", self.static.append,
                                      QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))

    def _on_tf(self, msg):
        for ts in msg.transforms:
            st = ts.header.stamp.sec * 1_000_000_000 + ts.header.stamp.nanosec
            t, r = ts.transform.translation, ts.transform.rotation
            self.dynamic[st] = (ts.header.frame_id, ts.child_frame_id,
                                [t.x, t.y, t.z], [r.x, r.y, r.z, r.w])


def test_tf_follows_the_truth_and_static_imu_frame(tmp_path):
    assert TFMessage is not None, "tf2_msgs missing: run `bash tools/build_tf2_msgs.sh .venv`"
    scenario = write_scenario(tmp_path / "tiny.yaml", duration_s=3.0)
    gen_off = generate(load_scenario(scenario), seed=1)
    with graph() as g:
        listener = g.add_probe(TfListener)
        gen = g.add(lambda c: GeneratorNode(context=c, parameter_overrides=params(
            scenario=str(scenario), seed=1, time_scale=5.0, wait_for_subscriptions=1)))
        assert g.join(gen, 60)
        wait_for(lambda: len(listener.dynamic) >= len(gen_off.truth) and listener.static, 5.0)
    odom = m.decode_odometry(m.encode_truth(gen_off.truth, gen_off.origin)[0].data)
    assert len(listener.static) >= 1
    st = listener.static[-1].transforms[0]
    assert (st.header.frame_id, st.child_frame_id) == ("base_link", "imu_link")
    assert [st.transform.rotation.x, st.transform.rotation.y, st.transform.rotation.z,
            st.transform.rotation.w] == [0.0, 0.0, 0.0, 1.0]
    assert [st.transform.translation.x, st.transform.translation.y,
            st.transform.translation.z] == [0.0, 0.0, 0.0]
    # reliable, deep history: every truth sample arrives; each equals the odometry pose
    assert len(listener.dynamic) == len(gen_off.truth)
    for k, stamp in enumerate(odom["stamp"]):
        frame, child, pos, q = listener.dynamic[int(stamp)]
        assert (frame, child) == ("map", "base_link")
        assert np.array_equal(pos, odom["position"][k]) and np.array_equal(q, odom["orientation"][k])


@pytest.mark.parametrize("publish_tf, publish_tf_static", [(False, True), (True, False)])
def test_publish_tf_and_publish_tf_static_are_independent(tmp_path, publish_tf,
                                                          publish_tf_static):
    # robot_localization: the EKF publishes odom -> base_link, so the truth's map -> base_link
    # must go (publish_tf false) while base_link -> imu_link stays on /tf_static
    assert TFMessage is not None, "tf2_msgs missing: run `bash tools/build_tf2_msgs.sh .venv`"
    scenario = write_scenario(tmp_path / "tiny.yaml", duration_s=2.0)
    n_truth = len(generate(load_scenario(scenario), seed=1).truth)
    with graph() as g:
        listener = g.add_probe(TfListener)
        gen = g.add(lambda c: GeneratorNode(context=c, parameter_overrides=params(
            scenario=str(scenario), seed=1, time_scale=5.0, wait_for_subscriptions=1,
            publish_tf=publish_tf, publish_tf_static=publish_tf_static)))
        assert g.join(gen, 60)
        wait_for(lambda: (len(listener.dynamic) >= n_truth or not publish_tf)
                 and (listener.static or not publish_tf_static), 5.0)
    assert len(listener.dynamic) == (n_truth if publish_tf else 0)
    if publish_tf_static:
        st = listener.static[-1].transforms[0]
        assert (st.header.frame_id, st.child_frame_id) == ("base_link", "imu_link")
    else:
        assert listener.static == []
