"""The seeds that keep an experiment's episodes apart: training, validation and the held-out test
suite never share a terrain, a command sequence or a sensor-noise stream.

- Training seed ``s`` (``0 <= s < MAX_TRAINING_SEED``): sub-environment ``i`` starts from seed
  ``first_training_seed(s) + i``, below every other seed here.
- Validation (training's held-out evaluations, which pick a run's ``best/`` model): episode ``k`` is
  reset with seed ``VALIDATION_SEED_BASE + k``.
- The test suite (``rvas-evaluate``, ``rvas-headroom``, the studies' tables): episode ``k`` is reset
  with seed ``EVAL_SEED_BASE + k``; no training or validation episode uses it.
"""

from __future__ import annotations

EVAL_SEED_BASE = 10_000
"""Evaluation episodes are reset with seeds from here on; training uses seeds below it."""

VALIDATION_SEED_BASE = EVAL_SEED_BASE + 50_000
"""Training's held-out evaluation resets episode ``k`` with seed ``VALIDATION_SEED_BASE + k``."""

MAX_TRAINING_SEED = EVAL_SEED_BASE // 1_000
"""Training seeds are ``0 .. MAX_TRAINING_SEED - 1``; sub-environment ``i`` of seed ``s`` starts from
seed ``1000 s + i``, below every evaluation seed."""


def first_training_seed(seed: int) -> int:
    """The reset seed of training seed ``seed``'s first sub-environment (sub-environment ``i``
    resets first with this plus ``i``): ``1000 seed``, below every evaluation seed for the
    :data:`MAX_TRAINING_SEED` training seeds."""
    return 1000 * int(seed)
