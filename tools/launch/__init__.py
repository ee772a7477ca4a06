"""Starting teams: child processes always stopped (:mod:`.processes`), :func:`~.spawn.spawn` (:mod:`.spawn`),
fault schedules (:mod:`.fault_schedule`) and the demo (:mod:`.demo`)."""
