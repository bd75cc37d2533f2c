"""Sim2sim evaluation harness: task suites, perturbations, decision modes incl. the sliding-horizon oracle,
the paper's metrics, D_Op generation, and the ``bat-eval`` command (see docs/eval.md)."""
