"""A ROS2 bag written with rosbags and read back through the reader."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.rosbag2 import Writer
from rosbags.typesys import Stores, get_typestore

from perception.errors import PerceptionError
from perception.rosbag_reader import RosbagRecording

TS = get_typestore(Stores.ROS2_HUMBLE)
T = TS.types


def header(t: float):
    sec = int(t)
    return T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=round((t - sec) * 1e9)),
        frame_id="cam",
    )


def image(t, array, encoding):
    h, w = array.shape[:2]
    data = np.ascontiguousarray(array).view(np.uint8).reshape(-1)
    return T["sensor_msgs/msg/Image"](
        header=header(t),
        height=h,
        width=w,
        encoding=encoding,
        is_bigendian=0,
        step=data.size // h,
        data=data,
    )


def write_bag(path, n=5, skip_depth=(), colour_order=None):
    """A bag of n colour frames at 20 Hz and their depth 4 ms later; ``colour_order`` writes
    the colour messages in that order of their frames (stamps unchanged), after the depth."""
    rng = np.random.default_rng(0)
    colours, depths = [], []
    roi = T["sensor_msgs/msg/RegionOfInterest"](
        x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
    )
    with Writer(path, version=8) as w:
        cc = w.add_connection("/camera/color/image_raw", "sensor_msgs/msg/Image", typestore=TS)
        cd = w.add_connection(
            "/camera/aligned_depth_to_color/image_raw", "sensor_msgs/msg/Image", typestore=TS
        )
        ci = w.add_connection(
            "/camera/color/camera_info", "sensor_msgs/msg/CameraInfo", typestore=TS
        )
        k = np.array([610.0, 0, 321.0, 0, 612.0, 239.0, 0, 0, 1.0])
        info = T["sensor_msgs/msg/CameraInfo"](
            header=header(0.0),
            height=48,
            width=64,
            distortion_model="plumb_bob",
            d=np.zeros(5),
            k=k,
            r=np.eye(3).ravel(),
            p=np.zeros(12),
            binning_x=0,
            binning_y=0,
            roi=roi,
        )
        w.write(ci, 0, TS.serialize_cdr(info, "sensor_msgs/msg/CameraInfo"))
        for i in range(n):
            t = 1.0 + 0.05 * i
            rgb = rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)
            dep = rng.integers(0, 4000, (48, 64)).astype(np.uint16)
            colours.append(rgb)
            depths.append(dep)
            if colour_order is None:
                message = TS.serialize_cdr(image(t, rgb, "rgb8"), "sensor_msgs/msg/Image")
                w.write(cc, int(t * 1e9), message)
            if i not in skip_depth:
                td = t + 0.004  # depth stamped 4 ms later
                w.write(
                    cd,
                    int(td * 1e9),
                    TS.serialize_cdr(image(td, dep, "16UC1"), "sensor_msgs/msg/Image"),
                )
        for k, i in enumerate(colour_order or ()):
            t = 1.0 + 0.05 * i
            message = TS.serialize_cdr(image(t, colours[i], "rgb8"), "sensor_msgs/msg/Image")
            w.write(cc, int((2.0 + 0.05 * k) * 1e9), message)
    return colours, depths


def reader(path, **kw):
    return RosbagRecording(
        path,
        "/camera/color/image_raw",
        "/camera/aligned_depth_to_color/image_raw",
        "/camera/color/camera_info",
        **kw,
    )


def test_bag_round_trip(tmp_path):
    colours, depths = write_bag(tmp_path / "bag")
    rec = reader(tmp_path / "bag")
    assert rec.intrinsics.fx == 610.0 and rec.intrinsics.cx == 321.0 and rec.intrinsics.fy == 612.0
    frames = list(rec.frames())
    assert len(frames) == 5 and rec.dropped == 0
    for f, rgb, dep in zip(frames, colours, depths, strict=True):
        np.testing.assert_array_equal(f.color, rgb[:, :, ::-1])  # rgb8 → BGR
        expected = np.where(dep == 0, np.nan, dep * 0.001)
        np.testing.assert_allclose(f.depth, expected)
    assert frames[1].t == pytest.approx(1.05)


def test_unpaired_frames_are_dropped_and_bad_topics_named(tmp_path):
    write_bag(tmp_path / "bag", n=6, skip_depth=(2, 3))
    rec = reader(tmp_path / "bag", tolerance=0.02)
    assert len(rec) == 4 and rec.dropped == 2
    with pytest.raises(PerceptionError, match="no topics"):
        RosbagRecording(
            tmp_path / "bag",
            "/nope",
            "/camera/aligned_depth_to_color/image_raw",
            "/camera/color/camera_info",
        )
    with pytest.raises(PerceptionError, match="not found"):
        reader(tmp_path / "missing")


def test_frames_are_decoded_when_due_not_when_the_bag_is_opened(tmp_path, monkeypatch):
    """Opening reads stamps only; while frames are read, only the images of frames not yet
    given out are held (here: at most the next frame's)."""
    import perception.rosbag_reader as module

    write_bag(tmp_path / "bag", n=8)
    decoded = []
    real = module.image_to_array
    monkeypatch.setattr(module, "image_to_array", lambda msg: decoded.append(1) or real(msg))
    rec = reader(tmp_path / "bag")
    assert decoded == [] and len(rec) == 8
    frames = rec.frames()
    for k in range(8):
        next(frames)
        assert len(decoded) <= 2 * (k + 1) + 1  # this frame's pair and at most one image more
    assert len(decoded) == 16


def test_frames_come_in_stamp_order_when_the_bag_order_differs(tmp_path):
    order = [3, 0, 4, 1, 2]
    colours, depths = write_bag(tmp_path / "bag", n=5, colour_order=order)
    frames = list(reader(tmp_path / "bag").frames())
    assert [f.t for f in frames] == pytest.approx([1.0 + 0.05 * i for i in range(5)])
    for f, rgb, dep in zip(frames, colours, depths, strict=True):
        np.testing.assert_array_equal(f.color, rgb[:, :, ::-1])
        np.testing.assert_allclose(f.depth, np.where(dep == 0, np.nan, dep * 0.001))
