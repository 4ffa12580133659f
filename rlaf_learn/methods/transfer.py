"""The transfer methods: an RLAF student that uses a teacher's automaton transition values.

Each is an RLAF method of :mod:`~rlaf_learn.methods.rlaf` or
:mod:`~rlaf_learn.methods.online` with the distilled table ``Q_dfa(q, sigma)``
of :mod:`rlaf_learn.feedback.transition_values` (setting ``transition_values``,
a JSON file; ``rlaf transfer`` distils and fills it in):

==============================  ===================================================
``static-pref``, ``dynamic-pref``,  preferences ranked by the combined score
``online-pref``                     ``w_s N_s - w_d d + w_q sum_t Q_dfa(q_t, sigma_t)``
``...-pref-plan``                   the same, and the Q-learner's TD target annealed from
                                    the teacher's value: ``beta Q_dfa(q, L(s')) + (1 -
                                    beta) (r + gamma max Q)``, ``beta = rho ** n(q, L(s'))``
                                    with ``n`` the student's updates of that transition
==============================  ===================================================

In the score the teacher's values are mapped affinely onto [0, 1] (their
units are the teacher's reward's, which is not the student's); ``w_q`` then
weighs a segment's transition values, at most one per step, against
``w_s`` per subgoal. The ``-plan`` target uses the values as they are: a
teacher trained by an RLAF method has the student's units (its learned
reward is anchored the same way, :func:`~rlaf_learn.methods.rlaf.learned_table`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from rlaf_learn.agents.q_learning import RewardTable, TransitionPrior
from rlaf_learn.feedback.scoring import combined_scores
from rlaf_learn.feedback.trajectories import Segments
from rlaf_learn.feedback.transition_values import letter_values, load_transition_values
from rlaf_learn.methods.base import Method, register_method
from rlaf_learn.methods.online import OnlineMethod, OnlineSettings
from rlaf_learn.methods.rlaf import DynamicMethod, DynamicSettings, StaticMethod, StaticSettings
from rlaf_learn.settings import require_fields
from rlaf_learn.tasks.product import TabularProduct
from rlaf_spec.errors import RlafError

if TYPE_CHECKING:
    from collections.abc import Callable

    import torch

__all__ = ["DynamicPrefPlanSettings", "DynamicPrefSettings", "OnlinePrefPlanSettings",
           "OnlinePrefSettings", "StaticPrefPlanSettings", "StaticPrefSettings",
           "TRANSFER_METHODS", "teacher_values"]


@dataclass(frozen=True)
class PrefFields:
    """What every transfer method adds to its RLAF method's settings.

    The first base of each transfer method's settings class, so that its
    ``__post_init__`` runs the RLAF method's checks (next in the MRO) and then
    :meth:`check_transfer`, the one place the six classes check their own fields.
    """

    transition_values: str | None = None
    """The teacher's distilled transition values (a JSON file of `rlaf transfer`); required."""
    w_q: float = 1.0
    """Weight of the transition-value term of the combined score (values mapped to [0, 1])."""

    def __post_init__(self) -> None:
        # The RLAF settings come after this mixin in the MRO (its own base, object, has no
        # __post_init__: hence the ignore).
        super().__post_init__()  # type: ignore[misc]
        self.check_transfer()

    def check_transfer(self) -> None:
        """Check the fields the transfer adds (each ``-plan`` class adds its own)."""
        require_fields(self, {"w_q": (0.0 <= self.w_q <= 1e6, "must be in [0, 1e6]")})


@dataclass(frozen=True)
class PlanFields(PrefFields):
    """What the ``-plan`` methods add: the annealing of the TD target."""

    rho: float = 0.99
    """beta = rho ** n(q, L(s')) weighs the teacher's value in the TD target; 0: no teacher."""

    def check_transfer(self) -> None:
        super().check_transfer()
        require_fields(self, {"rho": (0.0 <= self.rho < 1.0, "must be in [0, 1)")})


@dataclass(frozen=True)
class StaticPrefSettings(PrefFields, StaticSettings):
    """Settings of ``static-pref``."""


@dataclass(frozen=True)
class DynamicPrefSettings(PrefFields, DynamicSettings):
    """Settings of ``dynamic-pref``."""


@dataclass(frozen=True)
class OnlinePrefSettings(PrefFields, OnlineSettings):
    """Settings of ``online-pref``."""


@dataclass(frozen=True)
class StaticPrefPlanSettings(PlanFields, StaticPrefSettings):
    """Settings of ``static-pref-plan``."""


@dataclass(frozen=True)
class DynamicPrefPlanSettings(PlanFields, DynamicPrefSettings):
    """Settings of ``dynamic-pref-plan``."""


@dataclass(frozen=True)
class OnlinePrefPlanSettings(PlanFields, OnlinePrefSettings):
    """Settings of ``online-pref-plan``."""


def teacher_values(product: TabularProduct, settings: Any, method: str
                   ) -> tuple[np.ndarray, np.ndarray]:
    """``(raw, unit)``: ``Q_dfa(q, sigma)`` ``(Q, L)`` from ``settings.transition_values``
    for ``product``, as distilled and mapped affinely onto [0, 1]."""
    path = settings.transition_values
    if path is None:
        raise RlafError(f"--method {method} needs the teacher's table: --transition-values FILE "
                        "(`rlaf transfer` distils one and passes it)")
    raw = letter_values(load_transition_values(path, product.dfa), product)
    lo, hi = float(raw.min()), float(raw.max())
    return raw, (raw - lo) / (hi - lo if hi - lo > 1e-12 else 1.0)


class _Plan(Method):
    """What the ``-plan`` methods add to their ``-pref`` method (a mixin, first in the bases):
    the :class:`TransitionPrior` on every table they hand out, and its counts checkpointed."""

    q_dfa_raw: np.ndarray

    def __init__(self, product: TabularProduct, settings: Any, *, gamma: float,
                 seed: int) -> None:
        super().__init__(product, settings, gamma=gamma, seed=seed)
        self.prior = TransitionPrior.for_product(product, self.q_dfa_raw, settings.rho)

    def restore_table(self, table: RewardTable) -> RewardTable:
        return replace(table, prior=self.prior)

    def state(self) -> tuple[dict[str, Any], dict[str, np.ndarray], dict[str, torch.Tensor]]:
        js, arrays, tensors = super().state()
        arrays["prior_count"] = self.prior.count
        return js, arrays, tensors

    def load_state(self, js: dict[str, Any], arrays: dict[str, np.ndarray],
                   tensors: dict[str, torch.Tensor]) -> None:
        super().load_state(js, arrays, tensors)
        count = arrays["prior_count"]
        if count.shape != self.prior.count.shape:
            raise ValueError("the checkpoint's transition counts do not fit this product")
        self.prior.count[:] = count


class _Pref(Method):
    """What the ``-pref`` methods add to their method (a mixin, first in the bases): the
    teacher's transition values, and the weights of the combined score."""

    transfer: ClassVar[bool] = True
    #: The teacher's values index the tabular model's label sets: tabular route only.
    neural: ClassVar[bool] = False
    #: The teacher's values mapped onto [0, 1] (``static``'s and ``dynamic``'s own field,
    #: ``None`` there without a teacher).
    q_dfa: np.ndarray | None

    def __init__(self, product: TabularProduct, settings: Any, *, gamma: float,
                 seed: int) -> None:
        super().__init__(product, settings, gamma=gamma, seed=seed)
        self.q_dfa_raw, self.q_dfa = teacher_values(product, settings, self.name)
        self.weights = replace(settings.weights, w_q=settings.w_q)


@register_method
class StaticPref(_Pref, StaticMethod):
    """``static`` with the combined score."""

    name = "static-pref"
    summary = "static, preferences by the combined score with a teacher's transition values"
    Settings: ClassVar[type[Any]] = StaticPrefSettings


@register_method
class DynamicPref(_Pref, DynamicMethod):
    """``dynamic`` with the combined score."""

    name = "dynamic-pref"
    summary = "dynamic, preferences by the combined score with a teacher's transition values"
    Settings: ClassVar[type[Any]] = DynamicPrefSettings


@register_method
class OnlinePref(_Pref, OnlineMethod):
    """``online`` with the combined score on its relabelled windows."""

    name = "online-pref"
    summary = "online, windows ranked by the combined score with a teacher's transition values"
    Settings: ClassVar[type[Any]] = OnlinePrefSettings
    settings: OnlinePrefSettings

    def window_scores(self, states: np.ndarray, dfa: np.ndarray) -> np.ndarray:
        # A window is a segment whose actions the score does not read.
        p = self.product
        windows = Segments(states, dfa, np.zeros((states.shape[0], states.shape[1] - 1),
                                                 dtype=np.int64), p.label_ids[states])
        assert self.q_dfa is not None  # set by _Pref
        return combined_scores(p, windows, self.q_dfa, self.weights)


class _FittedPlan(_Plan):
    """:class:`_Plan` for the methods whose tables come from reward fits (``_fit``)."""

    def _fit(self, call: Callable[[], Any]) -> RewardTable:
        return self.restore_table(super()._fit(call))  # type: ignore[misc]  # the RLAF method's


@register_method
class StaticPrefPlan(_FittedPlan, StaticPref):
    """``static-pref`` with the annealed TD target."""

    name = "static-pref-plan"
    summary = "static-pref, and the Q-learner's target annealed from the teacher's values"
    Settings: ClassVar[type[Any]] = StaticPrefPlanSettings


@register_method
class DynamicPrefPlan(_FittedPlan, DynamicPref):
    """``dynamic-pref`` with the annealed TD target."""

    name = "dynamic-pref-plan"
    summary = "dynamic-pref, and the Q-learner's target annealed from the teacher's values"
    Settings: ClassVar[type[Any]] = DynamicPrefPlanSettings


@register_method
class OnlinePrefPlan(_Plan, OnlinePref):
    """``online-pref`` with the annealed TD target."""

    name = "online-pref-plan"
    summary = "online-pref, and the Q-learner's target annealed from the teacher's values"
    Settings: ClassVar[type[Any]] = OnlinePrefPlanSettings

    def _table(self) -> RewardTable:
        return self.restore_table(super()._table())


#: The transfer methods, by name: they need a teacher's table (``rlaf transfer``).
TRANSFER_METHODS = ("static-pref", "dynamic-pref", "online-pref", "static-pref-plan",
                    "dynamic-pref-plan", "online-pref-plan")
