"""Robust estimation by the team of block Gauss–Newton agents (``--robust gnc-tls``): GNC's outer
loop distributed (:mod:`.agent`), with each measurement's weight decided by one agent (:mod:`.ledger`)."""
