"""What is estimated, and from what: pose graphs (:mod:`.graph`), scenario documents (:mod:`.scenario`),
each agent's share of them (:mod:`.local`: the consensus view, :mod:`.local_graph`: robot trajectories),
and per-agent files (:mod:`.agent_file`)."""
