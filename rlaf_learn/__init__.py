"""rlaf_learn: environments, scoring, preferences, reward learning, agents, CLI.

Importing this package registers the `rlaf/` gymnasium environments.
"""

from rlaf_learn.envs.registry import register_envs as _register_envs

_register_envs()
