"""rlaf_learn: environments, scoring, preferences, reward learning, agents, CLI.

Importing this package registers the `rlaf/` gymnasium environments.
"""
