"""Recorded data, ROS-free: MCAP bags through rosbags (``bags``), message decoding
(``decode``), training samples from episode bags (``demos``) and the topic names (``topics``)."""
