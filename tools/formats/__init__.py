"""File formats swarmpose reads and writes: g2o pose graphs (:mod:`.g2o`), TUM trajectories (:mod:`.tum`),
ROS 2 bags (MCAP) of a team's estimates (:mod:`.bag`)."""
