"""Demonstration data: the DemoSet record, its sources and preprocessing.

``demoset`` (the record), ``sources`` (files, globs, folders, rosbag2, ``lasa:NAME``),
``csvfile``, ``mcap``, ``lasa`` (the readers), ``preprocess`` (training data),
``selection`` (choosing demonstrations by index), ``quaternion`` (their products, shared
with the run logs).
"""
