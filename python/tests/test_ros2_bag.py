"""ROS 2 bags (MCAP): what `echoslam convert` writes decodes with the ROS 2 tools' own decoder
(mcap-ros2-support), and a bag written by them (odometry, ground truth and two sensors at different rates)
converts through a topic map and runs through `echoslam slam`."""

import json
import math

import numpy as np
import pytest

import echoslam

mcap_ros2_reader = pytest.importorskip("mcap_ros2.reader")
mcap_ros2_writer = pytest.importorskip("mcap_ros2.writer")

SEP = "=" * 80 + "\n"
HEADER = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n" + SEP + \
    "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
POSE = "MSG: geometry_msgs/Pose\nPoint position\nQuaternion orientation\n" + SEP + \
    "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n" + SEP + \
    "MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n"
ODOMETRY = ("std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n"
            "geometry_msgs/TwistWithCovariance twist\n" + SEP + HEADER + SEP +
            "MSG: geometry_msgs/PoseWithCovariance\nPose pose\nfloat64[36] covariance\n" + SEP + POSE + SEP +
            "MSG: geometry_msgs/TwistWithCovariance\nTwist twist\nfloat64[36] covariance\n" + SEP +
            "MSG: geometry_msgs/Twist\nVector3 linear\nVector3 angular\n" + SEP +
            "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n")
POSE_STAMPED = "std_msgs/Header header\ngeometry_msgs/Pose pose\n" + SEP + HEADER + SEP + POSE
LAYOUT = ("MSG: std_msgs/MultiArrayLayout\nMultiArrayDimension[] dim\nuint32 data_offset\n" + SEP +
          "MSG: std_msgs/MultiArrayDimension\nstring label\nuint32 size\nuint32 stride\n")


def _messages(path):
    by_topic = {}
    for m in mcap_ros2_reader.read_ros2_messages(str(path)):
        by_topic.setdefault(m.channel.topic, []).append(m)
    return by_topic


def _yaw(q):
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def test_an_exported_bag_decodes_with_the_ros2_decoder(cli, tmp_path, scenario_file):
    cli("simulate", scenario_file, "--out", "dataset", cwd=tmp_path)
    cli("convert", "dataset", "run.mcap", cwd=tmp_path)
    dataset = echoslam.Dataset.open(tmp_path / "dataset")
    n = len(dataset)
    msgs = _messages(tmp_path / "run.mcap")
    assert {t: len(m) for t, m in msgs.items()} == {"/odom": n, "/ground_truth": n, "/echoslam/frame": n, "/echoslam/sonar": n}
    gt = dataset.ground_truth
    # /odom is the dead-reckoned pose of the recorded increments, from the origin.
    x = y = yaw = 0.0
    for k, (odom, truth) in enumerate(zip(msgs["/odom"], msgs["/ground_truth"])):
        dx, dy, dyaw = dataset.odometry[k]
        x, y, yaw = x + math.cos(yaw) * dx - math.sin(yaw) * dy, y + math.sin(yaw) * dx + math.cos(yaw) * dy, yaw + dyaw
        p = odom.ros_msg.pose.pose
        assert abs(p.position.x - x) < 1e-9 and abs(p.position.y - y) < 1e-9
        assert abs(math.remainder(_yaw(p.orientation) - yaw, math.tau)) < 1e-9
        q = truth.ros_msg.pose
        assert q.position.x == gt[k, 0] and q.position.y == gt[k, 1]
        assert abs(math.remainder(_yaw(q.orientation) - gt[k, 2], math.tau)) < 1e-12
        assert odom.log_time_ns == round(dataset.time_s[k] * 1e9)
        stamp = odom.ros_msg.header.stamp
        assert abs(stamp.sec + stamp.nanosec * 1e-9 - dataset.time_s[k]) < 1e-9
    # The sonar's 12-bit codes as Int16MultiArray, channel x sample, exactly the dataset's samples.
    sonar = dataset.echoes("sonar")
    step = dataset.header["sensors"][0]["adc_step"]
    for k, m in enumerate(msgs["/echoslam/sonar"]):
        assert m.schema.name == "std_msgs/msg/Int16MultiArray"
        assert [(d.label, d.size) for d in m.ros_msg.layout.dim] == [("channel", sonar.shape[1]), ("sample", sonar.shape[2])]
        assert np.array_equal((np.asarray(m.ros_msg.data, dtype=np.float64) * step).astype(np.float32), sonar[k].ravel())


def _circle(t):
    """A robot driving a 2 m circle at 0.2 m/s: x, y, heading at time t (s)."""
    a = 0.1 * t
    return 2.0 * math.sin(a), 2.0 - 2.0 * math.cos(a), a


def _stamp(t_ns):
    return {"sec": t_ns // 1_000_000_000, "nanosec": t_ns % 1_000_000_000}


def _pose(x, y, yaw):
    return {"position": {"x": x, "y": y, "z": 0.0},
            "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)}}


def _ear_code(ear, k, j):
    return int(round(10000 * math.sin(0.01 * j * (1 + k % 5) + (0.5 if ear == "right" else 0.0))))


def test_a_bag_from_ros2_tools_converts_through_a_topic_map_and_runs(cli, tmp_path):
    t0 = 1_700_000_000 * 1_000_000_000  # an epoch time, as rosbag2 records
    with open(tmp_path / "robot.mcap", "wb") as f:
        w = mcap_ros2_writer.Writer(f)
        odom = w.register_msgdef("nav_msgs/msg/Odometry", ODOMETRY)
        pose = w.register_msgdef("geometry_msgs/msg/PoseStamped", POSE_STAMPED)
        f32 = w.register_msgdef("std_msgs/msg/Float32MultiArray", "MultiArrayLayout layout\nfloat32[] data\n" + SEP + LAYOUT)
        i16 = w.register_msgdef("std_msgs/msg/Int16MultiArray", "MultiArrayLayout layout\nint16[] data\n" + SEP + LAYOUT)
        audio = w.register_msgdef("audio_common_msgs/msg/AudioData", "uint8[] data\n")
        events = []
        # A sonar pulse before any odometry: no frame.
        events.append((0, "sonar", None))
        for k in range(1, 601):  # odometry at 20 Hz for 30 s
            events.append((k * 50_000_000, "odom", None))
        for k in range(1, 301):  # ground truth at 10 Hz
            events.append((k * 100_000_000, "truth", None))
        for k in range(1, 600):  # radar at 20 Hz, 30 ms before the odometry instants
            events.append((k * 50_000_000 + 20_000_000, "radar", k))
        for k in range(1, 120):  # sonar at 4 Hz, on odometry instants: the left ear, then the right
            events.append((k * 250_000_000, "sonar", k))
            events.append((k * 250_000_000, "right", k))
        events.sort(key=lambda e: (e[0], e[1] != "odom"))
        for t, kind, k in events:
            x, y, yaw = _circle(t * 1e-9)
            log = t0 + t
            if kind == "odom":
                w.write_message("/wheel/odom", odom, {
                    "header": {"stamp": _stamp(log), "frame_id": "odom"}, "child_frame_id": "base_link",
                    "pose": {"pose": _pose(x, y, yaw), "covariance": [0.0] * 36},
                    "twist": {"twist": {"linear": {"x": 0.2, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.1}},
                              "covariance": [0.0] * 36}}, log_time=log, publish_time=log)
            elif kind == "truth":
                w.write_message("/mocap/pose", pose, {"header": {"stamp": _stamp(log), "frame_id": "map"}, "pose": _pose(x, y, yaw)},
                                log_time=log, publish_time=log)
            elif kind == "radar":
                codes = [(k * 7 + j) % 200 - 100 for j in range(300)]
                w.write_message("/radar/scan", i16, {"layout": {"dim": [], "data_offset": 0}, "data": codes}, log_time=log, publish_time=log)
            else:
                # Each ear's pulse as audio: 400 S16LE samples.
                codes = np.array([_ear_code(kind, k or 0, j) for j in range(400)], dtype="<i2")
                topic = "/sonar/right" if kind == "right" else "/sonar/left"
                w.write_message(topic, audio, {"data": list(codes.tobytes())}, log_time=log, publish_time=log)
        w.finish()
    (tmp_path / "topics.toml").write_text(
        'odometry = "/wheel/odom"\nground_truth = "/mocap/pose"\nmax_skew_s = 0.05\n'
        '[[sensors]]\nname = "sonar"\ntopics = ["/sonar/left", "/sonar/right"]\nkind = "sonar"\nfs_hz = 400000.0\nunit = "Pa"\n'
        'code_scale = 3.0517578125e-05\n'
        '[[sensors]]\nname = "radar"\ntopic = "/radar/scan"\nkind = "radar"\nfs_hz = 39e9\ncode_scale = 0.001\n')
    out = cli("convert", "robot.mcap", "dataset", "--topics", "topics.toml", cwd=tmp_path).decode()
    # 119 sonar pulses with odometry around them, each with both ears (the right one comes after the left)
    # and a radar scan 30 ms older; the first had no odometry before it.
    assert "119 frames" in out and "1 messages of the first sensor made no frame" in out, out
    dataset = echoslam.Dataset.open(tmp_path / "dataset")
    assert len(dataset) == 119 and dataset.sensors == ["sonar", "radar"]
    assert dataset.echoes("sonar").shape == (119, 2, 400) and dataset.echoes("radar").shape == (119, 1, 300)
    # The ears' audio codes x code_scale, left then right; radar codes x code_scale: frame f (the sonar
    # pulse at 0.25 (f + 1) s) holds scan 5 f + 4, 30 ms older.
    for f in (0, 57):
        for c, ear in enumerate(("left", "right")):
            codes = np.array([_ear_code(ear, f + 1, j) for j in range(400)], dtype=np.float64)
            assert np.array_equal(dataset.echoes("sonar")[f, c], (codes * 2.0 ** -15).astype(np.float32))
    for f in (0, 2, 118):
        expected = np.array([((5 * f + 4) * 7 + j) % 200 - 100 for j in range(300)], dtype=np.float64)
        assert np.array_equal(dataset.echoes("radar")[f, 0], (expected * 0.001).astype(np.float32))
    # Frame times from the first frame; odometry increments integrate back to the circle.
    assert np.allclose(dataset.time_s, 0.25 * np.arange(119), atol=1e-9)
    x, y, yaw = _circle(0.25)
    for k in range(1, 119):
        dx, dy, dyaw = dataset.odometry[k]
        x, y, yaw = x + math.cos(yaw) * dx - math.sin(yaw) * dy, y + math.sin(yaw) * dx + math.cos(yaw) * dy, yaw + dyaw
        cx, cy, cyaw = _circle(0.25 * (k + 1))
        assert abs(x - cx) < 1e-9 and abs(y - cy) < 1e-9 and abs(math.remainder(yaw - cyaw, math.tau)) < 1e-9
    # Ground truth at 10 Hz, interpolated at the sonar's instants (the 0.25 s ones fall between samples).
    gt = dataset.ground_truth
    cx, cy, _ = _circle(0.25 * 2)
    assert abs(gt[1, 0] - cx) < 1e-3 and abs(gt[1, 1] - cy) < 1e-3
    # The synthetic pulses are 1 ms long (0.17 m of range): the cochleogram reads what there is.
    (tmp_path / "slam.toml").write_text('[frontend]\nkind = "sonar_cochleogram"\nsensor = "sonar"\nrange_min_m = 0.02\nrange_max_m = 0.15\n')
    cli("slam", "dataset", "--config", "slam.toml", "--out", "slam", cwd=tmp_path)
    metrics = json.loads((tmp_path / "slam" / "metrics.json").read_text())
    # Scored against the bag's ground truth, every frame matched.
    assert metrics["frames"] == 119 and metrics["slam"][0]["trajectory"]["matched_poses"] == 119
