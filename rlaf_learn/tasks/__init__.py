"""Tasks: an environment, its labelling function and a spec, coupled as a product MDP.

Second stage of ``rlaf_learn`` after :mod:`rlaf_learn.envs`: the product of an
env and a DFA (:mod:`~rlaf_learn.tasks.product`), the ground truth every
method is judged by (:mod:`~rlaf_learn.tasks.ground_truth`) and the exact
planner of discrete products (:mod:`~rlaf_learn.tasks.solve`).
"""
