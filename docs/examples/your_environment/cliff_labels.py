"""Labelling function of CliffWalking-v1 for cliff_flag.ltl (docs/your-environment.md).

CliffWalking is a 4x12 grid; ``obs`` is the cell ``row * 12 + col``. The
agent starts at 36 (bottom left), the goal is 47 (bottom right), the cells
between them are the cliff (falling in sends the agent back to the start).
The flag stands in the top-left corner, cell 0.
"""

FLAG_CELL, GOAL_CELL = 0, 47


def label(env, obs, info):
    """``flag`` in the top-left corner, ``goal`` in the bottom-right one."""
    if obs == FLAG_CELL:
        return {"flag"}
    if obs == GOAL_CELL:
        return {"goal"}
    return set()
