"""The compiled maths driven from Python: which execution runs it (``execution``), stepping and
whole runs with their divergence checks (``runs``), and the simulated state (``state``)."""
