"""``tiring tune``: each cell's best cautiousness with a fraction of the exhaustive simulations.

- ``method``: the search (one surrogate of lambda over every cell and c_r of an algorithm, seeds
  spent where a cell's choice is still in doubt), a pure function of the evaluations made so far;
- ``driver``: the real run (the engine simulates what the method asks for) and the tune store;
- ``heldout``: the held-out replay scorer, the same method replayed against a complete exhaustive sweep store (lookups, no
  simulation), scored on seeds it never saw.
"""
from .driver import open_tune, tune
from .heldout import format_replay, replay

__all__ = ["tune", "open_tune", "replay", "format_replay"]
