"""Agents that learn a policy from a reward on the product MDP.

:mod:`~rlaf_learn.agents.q_learning`: vectorised tabular Q-learning, the agent of
every discrete method.

The neural agents, for products no table can hold (torch is imported only by
the modules that need it, never by this package):

- :mod:`~rlaf_learn.agents.observations`: observation spaces split into
  encodable numpy parts (Text and Graph parts dropped with one warning);
- :mod:`~rlaf_learn.agents.replay`: the replay buffer of product transitions,
  with exact reward relabelling and counterfactual replay across DFA states;
- :mod:`~rlaf_learn.agents.encoders`: torch encoders (MLP inputs, a small CNN,
  the one-hot DFA state) and the network heads;
- :mod:`~rlaf_learn.agents.off_policy`: what DQN and TD3 share (settings, the
  env loop, evaluation, checkpoints);
- :mod:`~rlaf_learn.agents.dqn` (discrete actions) and
  :mod:`~rlaf_learn.agents.td3` (``Box`` actions).
"""
