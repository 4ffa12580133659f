"""Automaton feedback: trajectories, their DFA scores, preferences, the learned reward.

The RLAF reward pipeline (DESIGN 5), one module a stage:
:mod:`~rlaf_learn.feedback.trajectories` -> :mod:`~rlaf_learn.feedback.scoring`
-> :mod:`~rlaf_learn.feedback.preferences` ->
:mod:`~rlaf_learn.feedback.reward_model` (the only one that imports torch).
"""
