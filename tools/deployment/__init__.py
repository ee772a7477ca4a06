"""Running a team across machines: inventories (:mod:`.inventory`), per-host plans (:mod:`.plan`),
development certificates (:mod:`.certs`) and running a plan's processes here (:mod:`.runner`)."""
