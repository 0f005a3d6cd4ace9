"""rosbag2 files with ``rosbags``, ROS-free: the par4 typestore (typestore), writing raw messages
(recorder), reading a bag from anywhere, salvage included (reader), rewriting stamps and ids for
a replay (rewrite) and its timing (playback); errors in errors."""

__all__ = ["errors", "playback", "reader", "recorder", "rewrite", "typestore"]
