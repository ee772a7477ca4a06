"""File formats swarmpose reads and writes: g2o and TORO pose graphs (:mod:`.g2o`, tags in :mod:`.tags`,
information matrices in :mod:`.information`), TUM and KITTI trajectories (:mod:`.trajectory`), ROS 2 bags
(MCAP) of a team's estimates (:mod:`.bag`)."""
