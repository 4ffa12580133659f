"""rlaf_spec: from `.ltl` text to a minimal, analysed, rendered DFA.

Pipeline: text --(parser, grammars/*.lark)--> Formula --(compile)--> DFA
--(analysis, render)--> distances, subgoals, DOT/SVG.

>>> import rlaf_spec
>>> dfa = rlaf_spec.compile("seq(a, b)")
>>> dfa.states, dfa.accepts([{"a"}, {"b"}]), dfa.accepts([{"a", "b"}])
(3, True, False)

This package never imports torch nor ``rlaf_learn``.
"""

from rlaf_spec.compile import compile
from rlaf_spec.dfa import DFA, Transition
from rlaf_spec.errors import RlafError, SpecError, StateLimitError
from rlaf_spec.formula import Formula
from rlaf_spec.parser import parse
from rlaf_spec.shipped import shipped_spec, shipped_tasks
from rlaf_spec.spec import Spec, load_spec, loads_spec

__all__ = [
    "DFA", "Formula", "RlafError", "Spec", "SpecError", "StateLimitError", "Transition",
    "compile", "load_spec", "loads_spec", "parse", "shipped_spec", "shipped_tasks",
]
