"""vlmnav on a robot: a ROS 2 node over DDS, and the replay of recorded bags.

The node (:mod:`vlmnav.ros.node`) speaks ROS 2's DDS conventions through Cyclone DDS's
Python binding, so it needs no ROS installation; the replay (:mod:`vlmnav.ros.replay`) reads
bags through ``rosbags``. Both drive the same :class:`~vlmnav.navigation.Navigator` as the
simulator. Install with ``pip install 'vlmnav[ros]'``.
"""
