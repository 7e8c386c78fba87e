"""Data the robotics world opens (docs/data.md): ROS 2 message types (``ros_types``), rosbag2
recordings in MCAP (``RosbagWriter``) and the recorder ``LeafSystem`` that writes a run's
signals to one (``RosRecorder``, ``RecordingConfig``)."""

from continuum_drake.data.rosbag import ROSBAG_VERSION, RosbagWriter, Topic

__all__ = ["ROSBAG_VERSION", "RosbagWriter", "Topic"]
