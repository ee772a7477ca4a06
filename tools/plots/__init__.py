"""Pictures: the analogues of the consensus paper's figures (:mod:`.paper_figures`); ``swarmpose plot``'s
figures of a team (:mod:`.team`, from what :mod:`.inputs` reads) and of benchmark documents (:mod:`.bench`)."""
