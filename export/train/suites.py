"""A larger train suite for D_Op: the built-in ``train`` sequences plus more drawn the same way.

``generate_suites(seed=0)`` draws the phrase pool, the 60 train sequences and the 40 held-out sequences
from one generator. :func:`extended_train_suite` replays exactly that draw (so ``train-000`` ...
``train-059`` are the built-in sequences, bit for bit, and their D_Op files are reused), then keeps drawing
``train-060`` ... from the same pool with every held-out transition banned, so the held-out suite still
tests transitions that never occur in training.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim2sim.eval.suite import GeneratorConfig, _phrase_pool, _sequence, dump_suite, generate_suites


def extended_train_suite(n_total: int, seed: int = 0, n_train: int = 60, n_heldout: int = 40,
                         control_dt: float = 0.02) -> dict:
    """The train suite mapping with ``n_total`` sequences (``n_total >= n_train``)."""
    cfg = GeneratorConfig()
    train_doc, _ = generate_suites(seed, n_train, n_heldout, cfg, control_dt)
    # replay the same draw to reach the generator state after the held-out split and its transitions
    rng = np.random.default_rng(seed)
    pool = _phrase_pool(rng, cfg, control_dt)
    seen: set[tuple] = set()
    for i in range(n_train):
        _, trans = _sequence(rng, cfg, pool, f"train-{i:03d}", set(), control_dt)
        seen |= trans
    held_trans: set[tuple] = set()
    for i in range(n_heldout):
        _, trans = _sequence(rng, cfg, pool, f"heldout-{i:03d}", seen, control_dt, max_tries=5000)
        held_trans |= trans
    seqs = list(train_doc["sequences"])
    for i in range(n_train, n_total):
        s, _ = _sequence(rng, cfg, pool, f"train-{i:03d}", held_trans, control_dt, max_tries=5000)
        seqs.append(s)
    return {**train_doc, "name": "train_ext", "sequences": seqs}


def write_extended_train_suite(path: Path, n_total: int, seed: int = 0) -> Path:
    """Write :func:`extended_train_suite` as a suite YAML at ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    dump_suite(extended_train_suite(n_total, seed), path)
    return path
