"""Trial recording: the recorder node and its rosbag2 MCAP writer, the re-indexer of a killed recorder's bag,
and the trial report read from a bag.
"""
