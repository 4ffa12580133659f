"""Agents that learn a policy from a reward on the product MDP.

:mod:`~rlaf_learn.agents.q_learning`: vectorised tabular Q-learning, the agent of
every discrete method.
"""
