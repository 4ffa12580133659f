"""Labelling function of FrozenLake-v1 for lake_gift.ltl (docs/your-environment.md).

``env`` is the unwrapped FrozenLakeEnv: ``env.desc`` is its map, one byte a
cell (S start, F frozen, H hole, G goal); ``obs`` is the agent's cell.
The gift lies in the top-right corner, cell 3 of the 4x4 map.
"""

GIFT_CELL = 3


def label(env, obs, info):
    """The propositions true in cell ``obs``: ``gift`` or ``goal`` (or none)."""
    if obs == GIFT_CELL:
        return {"gift"}
    if env.desc.flat[obs] == b"G":
        return {"goal"}
    return set()
