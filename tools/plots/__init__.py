"""Pictures: the analogues of the consensus paper's figures (:mod:`.paper_figures`)."""
