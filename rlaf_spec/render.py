"""Rendering a DFA as DOT and SVG (graphviz).

Accepting states are double circles, rejecting sinks grey, the initial state
has an incoming arrow, and edges carry their guards as minimised DNF.  DOT
text is written in one pass over the edges; ``dot`` itself lays out large
graphs in far more than linear time, so :func:`to_svg` refuses a DFA with
more than ``MAX_SVG_EDGES`` edges and says to use JSON or DOT instead.
"""

from __future__ import annotations

import graphviz

from rlaf_spec.analysis import rejecting_sinks
from rlaf_spec.dfa import DFA
from rlaf_spec.errors import RlafError

__all__ = ["to_dot", "to_svg", "MAX_SVG_EDGES"]

#: Past this many edges a picture is unreadable and `dot` takes minutes.
MAX_SVG_EDGES = 500


def _quote(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def to_dot(dfa: DFA, title: str | None = None) -> str:
    """The DOT source of ``dfa``.

    >>> from rlaf_spec import compile
    >>> print(to_dot(compile("F a")))  # doctest: +NORMALIZE_WHITESPACE
    digraph dfa {
      rankdir=LR;
      node [shape=circle, fontname="Helvetica"];
      edge [fontname="Helvetica", fontsize=11];
      __start [shape=point, width=0.1];
      __start -> 0;
      0 [label="0"];
      1 [label="1", shape=doublecircle];
      0 -> 0 [label="!a"];
      0 -> 1 [label="a"];
      1 -> 1 [label="true"];
    }
    """
    sinks = rejecting_sinks(dfa)
    lines = ["digraph dfa {", "  rankdir=LR;"]
    name = title if title is not None else dfa.name
    if name:
        lines.append(f"  label={_quote(name)}; labelloc=t;")
    lines += ['  node [shape=circle, fontname="Helvetica"];',
              '  edge [fontname="Helvetica", fontsize=11];',
              "  __start [shape=point, width=0.1];",
              f"  __start -> {dfa.initial};"]
    for q in range(dfa.states):
        attrs = [f'label="{q}"']
        if q in dfa.accepting:
            attrs.append("shape=doublecircle")
        if q in sinks:
            attrs.append('style=filled, fillcolor="#cccccc", color="#888888"')
        lines.append(f"  {q} [{', '.join(attrs)}];")
    lines += [f"  {t.src} -> {t.dst} [label={_quote(t.guard)}];" for t in dfa.iter_transitions()]
    lines.append("}")
    return "\n".join(lines) + "\n"


def to_svg(dfa: DFA, title: str | None = None, max_edges: int = MAX_SVG_EDGES) -> str:
    """The SVG picture of ``dfa``; needs graphviz's ``dot`` program.

    Raises :class:`RlafError` for a DFA with more than ``max_edges`` edges.
    """
    edges = dfa.edge_count()
    if edges > max_edges:
        raise RlafError(
            f"the DFA has {dfa.states:,} states and {edges:,} edges: too many to draw "
            f"(the limit is {max_edges:,} edges, and `dot` would take very long); "
            "use `--format json` (or `--format dot`) instead")
    try:
        svg: str = graphviz.Source(to_dot(dfa, title)).pipe(format="svg", encoding="utf-8")
    except graphviz.ExecutableNotFound:
        raise RlafError("rendering SVG needs graphviz's `dot` program, which is not on PATH; "
                        "install it (Debian: apt-get install graphviz) or use --format dot"
                        ) from None
    except graphviz.CalledProcessError as exc:
        raise RlafError(f"dot failed: {exc.stderr}") from None
    return svg
