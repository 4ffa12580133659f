"""Shared pytest configuration."""

# The reference worker runs inside the ltlf2dfa venv (it imports ltlf2dfa and
# the old `lark-parser`); it is not importable here, so doctest collection
# must not import it.
collect_ignore = ["reference/ltlf2dfa_worker.py"]
