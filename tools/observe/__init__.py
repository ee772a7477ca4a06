"""Watching a team: the network feed (:mod:`.feed`), the observer and its report (:mod:`.observer`),
:func:`~.watch.observe` (:mod:`.watch`) and the terminal dashboard (:mod:`.dashboard`)."""
