"""Training methods: where each one's reward comes from, and when it changes.

:mod:`~rlaf_learn.methods.base` defines what a method is and the registry;
:mod:`~rlaf_learn.methods.baselines` the automaton baselines (``known``,
``shaping``, ``rm``, ``crm``, ``lpopl``); :mod:`~rlaf_learn.methods.rlaf` the
RLAF methods (``static``, ``dynamic``); :mod:`~rlaf_learn.methods.online` the
``online`` RLAF method; :mod:`~rlaf_learn.methods.transfer` the transfer methods
(``static-pref``, ..., ``online-pref-plan``). Importing this package registers them
all, in that order.
"""

from rlaf_learn.methods import baselines, online, rlaf, transfer
from rlaf_learn.methods.base import (
    METHODS,
    Method,
    NoSettings,
    get_method,
    register_method,
    step_reward,
)

__all__ = ["METHODS", "Method", "NoSettings", "baselines", "get_method", "online",
           "register_method", "rlaf", "step_reward", "transfer"]
