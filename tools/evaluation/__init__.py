"""Judging results from outside: errors to ground truth (:mod:`.truth`) and what a file holds (:mod:`.describe`)."""
