"""
``imu_mount`` live: the generator's latched ``/tf_static`` is the real base_link -> imu_link
transform (lever arm, ``q_bs``), and the ins node compensates the mount from the metadata
exactly as ``trajgen ins`` does on the recorded bag (same messages), which
``test_sensor_cli`` shows navigates base_link; with ``vibration`` (sinusoidal lines and a
random part from the seed) too: both start at the vibrating IMU's state, rebuilt from the
metadata.
"""

import math

import numpy as np
import pytest

from ros_helpers import graph, params, same_messages, wait_for
from test_ros_tf import TFMessage, TfListener
from trajgen_ros.apps import cli
from trajgen_ros.io.bag import read_bag, read_raw
from trajgen_ros.ros.generator import GeneratorNode
from trajgen_ros.ros.ins import InsNode
from trajgen_ros.ros.recorder import RecorderNode

TEXT = """name: mounted
origin: {lat_deg: 45.0, lon_deg: 10.0, h_m: 100.0}
initial: {speed_mps: 10.0}
imu_rate_hz: 100
truth_rate_hz: 10
joins: smooth
imu_errors: ideal
imu_mount: {lever_arm_m: [0.5, -0.25, 0.75], rpy_deg: [30.0, -15.0, 120.0]}
segments:
  - {type: turn, bank_deg: 20, roll_rate_dps: 20, heading_change_deg: 20}
"""
VIBRATION = """vibration:
  sinusoidal:
    - {axis: x, kind: angular, frequency_hz: 5, amplitude_deg: 0.5, phase_deg: 90}
    - {axis: y, kind: angular, frequency_hz: 5, amplitude_deg: 0.5}
    - {axis: z, kind: linear, frequency_hz: 30, amplitude_m: 1.0e-4, phase_deg: 30}
  random: {f_lo_hz: 10, f_hi_hz: 20, resolution_hz: 1.0, linear_psd_g2_hz: [0, 2.0e-4, 0],
           angular_psd_rad2_s2_hz: [1.0e-5, 0, 0]}
"""


def _q_setrpy(r, p, y):
    """tf2::Quaternion::setRPY, written out (x, y, z, w)."""
    cr, sr, cp, sp = math.cos(r / 2), math.sin(r / 2), math.cos(p / 2), math.sin(p / 2)
    cy, sy = math.cos(y / 2), math.sin(y / 2)
    return np.array([sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy])


@pytest.mark.parametrize("vibrating", [False, True])
def test_tf_static_and_live_ins_compensate_the_mount(tmp_path, vibrating):
    assert TFMessage is not None, "tf2_msgs missing: run `bash tools/build_tf2_msgs.sh .venv`"
    scenario = tmp_path / "mounted.yaml"
    scenario.write_text(TEXT + (VIBRATION if vibrating else ""), encoding="utf-8")
    live, offline = tmp_path / "live", tmp_path / "offline"
    with graph() as g:
        listener = g.add_probe(TfListener)
        rec = g.add(lambda c: RecorderNode(context=c, parameter_overrides=params(
            output=str(live))))
        ins = g.add(lambda c: InsNode(context=c, parameter_overrides=params(
            algorithm="two_sample")))
        gen = g.add(lambda c: GeneratorNode(context=c, parameter_overrides=params(
            scenario=str(scenario), seed=1, time_scale=20.0, wait_for_subscriptions=10)))
        assert g.join(gen, 60)
        assert g.join(ins, 30), "ins did not finish after the generator left"
        assert g.join(rec, 30), "recorder did not stop"
        wait_for(lambda: listener.static, 5.0)
    st = listener.static[-1].transforms[0]
    assert (st.header.frame_id, st.child_frame_id) == ("base_link", "imu_link")
    tr, q = st.transform.translation, st.transform.rotation
    assert [tr.x, tr.y, tr.z] == [0.5, -0.25, 0.75]
    want = _q_setrpy(*(math.radians(x) for x in (30.0, -15.0, 120.0)))
    got = np.array([q.x, q.y, q.z, q.w])
    assert np.abs(got * np.sign(got[3]) - want * np.sign(want[3])).max() < 1e-15
    # trajgen generate writes the same latched /tf_static message into its bag
    generated = tmp_path / "generated"
    assert cli.main(["generate", str(scenario), "-o", str(generated), "--seed", "1"]) == 0
    g_raw, l_raw = read_raw(generated), read_raw(live)
    assert len(g_raw["/tf_static"]) == len(l_raw["/tf_static"]) == 1
    assert same_messages(g_raw["/tf_static"].data, l_raw["/tf_static"].data)
    assert set(l_raw) - set(g_raw) <= {"/tf", "/ins/odom", "/ins/fix"}
    assert cli.main(["ins", str(live), "-o", str(offline), "--algorithm", "two_sample"]) == 0
    meta = read_bag(live).metadata
    assert ("vibration" in meta) == vibrating and meta["seed"] == 1
    a, b = read_raw(live), read_raw(offline)
    for topic in ("/ins/odom", "/ins/fix"):
        assert len(a[topic]) == len(b[topic]) > 1
        assert same_messages(a[topic].data, b[topic].data), topic

