"""Making scenario and graph files: seeded generators (:mod:`.generators`), per-agent files
(:mod:`.split`) and noisy variants of a pose graph (:mod:`.perturb`)."""
