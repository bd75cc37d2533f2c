"""Evaluation output: the paper's table shapes (rich), JSON, and PNG plots.

* :func:`switching_table`: the shape of the paper's "switching-based control" table — Method, Switch,
  Reward, Succ. — as mean (std) over sequences.
* :func:`tracking_table`: the shape of its "motion tracking" table — success (n / total), tracking error
  leg / arm / all (rad), jerkiness (rad/s), perturbation robustness (pushes survived / N) — one column per
  mode.
* :func:`write_json`: ``{"suite": ..., "modes": {name: {success_rate, mean_reward, switches, n, ...,
  "runs": [...]}}}`` (NaN written as null).
* :func:`plot_success` and :func:`plot_timelines`: PNGs (success rate by mode; per-sequence switch
  timelines, one row per mode, dance segments shaded).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from rich.table import Table

MODE_LABELS = {"fixed_d": "pi_D (fixed)", "fixed_c": "pi_C (fixed)", "schedule": "Schedule", "heuristic": "Heur",
               "oracle": "Oracle", "option": "Option pred.", "pi_sw": "pi_sw", "bat": "BAT"}


def _ms(m: float, s: float, fmt: str = "{:.2f}") -> str:
    if m != m:
        return "-"
    return f"{fmt.format(m)} [dim]({fmt.format(s)})[/dim]"


def switching_table(modes: dict[str, dict[str, Any]], title: str = "Switching-based control") -> Table:
    """Method | Switch | Reward | Succ. (mean (std) over sequences)."""
    t = Table(title=title)
    for col in ("Method", "Switch", "Reward", "Succ."):
        t.add_column(col, justify="left" if col == "Method" else "right")
    best = max((m["success_rate"] for m in modes.values()), default=0.0)
    for name, m in modes.items():
        succ = f"{100 * m['success_rate']:.1f}%"
        t.add_row(MODE_LABELS.get(name, name), _ms(m["switches"], m["switches_std"]),
                  _ms(m["mean_reward"], m["mean_reward_std"]), f"[bold]{succ}[/bold]" if m["success_rate"] == best
                  else succ)
    return t


def _f4(m: dict[str, Any], k: str) -> str:
    return "-" if m[k] != m[k] else f"{m[k]:.4f} ({m[k + '_std']:.4f})"


TRACKING_ROWS = (
    ("Success (n / total)", lambda m: f"{m['successes']} / {m['n']}"),
    ("Tracking error - leg (rad)", lambda m: _f4(m, "err_legs")),
    ("Tracking error - arm (rad)", lambda m: _f4(m, "err_arms")),
    ("Tracking error - all (rad)", lambda m: _f4(m, "err_all")),
    ("Jerkiness (rad/s)", lambda m: _f4(m, "jerkiness")),
    ("Perturbation robustness (survived / N)", lambda m: f"{m['pushes_survived']} / {m['pushes_total']}"),
    ("Falls", lambda m: str(m["n_falls"])),
)
"""Rows of the tracking table: (label, cell text of one mode's aggregate)."""


def tracking_table(modes: dict[str, dict[str, Any]], title: str = "Tracking and robustness") -> Table:
    """Metric rows x mode columns, as the paper's single-motion comparison."""
    t = Table(title=title)
    t.add_column("Metric")
    for name in modes:
        t.add_column(MODE_LABELS.get(name, name), justify="right")
    for label, fn in TRACKING_ROWS:
        t.add_row(label, *(fn(m) for m in modes.values()))
    return t


def markdown_tables(modes: dict[str, dict[str, Any]]) -> str:
    """Both tables as Markdown (for docs/eval.md)."""
    lines = ["| Method | Switch | Reward | Succ. |", "|---|---:|---:|---:|"]
    for name, m in modes.items():
        lines.append(f"| {MODE_LABELS.get(name, name)} | {m['switches']:.2f} ({m['switches_std']:.2f}) | "
                     f"{m['mean_reward']:.1f} ({m['mean_reward_std']:.1f}) | {100 * m['success_rate']:.1f}% |")
    lines += ["", "| Metric | " + " | ".join(MODE_LABELS.get(n, n) for n in modes) + " |",
              "|---|" + "---:|" * len(modes)]
    for label, fn in TRACKING_ROWS:
        lines.append(f"| {label} | " + " | ".join(fn(m) for m in modes.values()) + " |")
    return "\n".join(lines)


def _clean(obj: Any) -> Any:
    if isinstance(obj, float):
        return None if math.isnan(obj) or math.isinf(obj) else obj
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    return obj


def write_json(path: str | Path, doc: dict[str, Any]) -> None:
    """Write the results document (NaN as null)."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(_clean(doc), indent=1))


def plot_success(modes: dict[str, dict[str, Any]], path: str | Path) -> None:
    """Bar chart of success rate (and pushes survived) by mode."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(modes)
    fig, ax = plt.subplots(figsize=(1.3 * len(names) + 2, 3.2))
    succ = [100 * modes[n]["success_rate"] for n in names]
    rob = [100 * modes[n]["pushes_survived"] / max(1, modes[n]["pushes_total"]) for n in names]
    x = range(len(names))
    ax.bar([i - 0.2 for i in x], succ, 0.4, label="task success", color="#3b6fb6")
    ax.bar([i + 0.2 for i in x], rob, 0.4, label="pushes survived", color="#c8553d")
    ax.set_xticks(list(x), [MODE_LABELS.get(n, n) for n in names])
    ax.set_ylabel("%")
    ax.set_ylim(0, 105)
    ax.legend(loc="upper left", fontsize=8)
    n = modes[names[0]]["n"] if names else 0
    ax.set_title(f"Success by mode ({n} sequences)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_timelines(runs_by_mode: dict[str, list[dict[str, Any]]], path: str | Path, max_sequences: int = 8) -> None:
    """Per-sequence switch timelines: for each sequence one panel, one row per mode (pi_C red, pi_D blue),
    dance ticks shaded, falls marked with x."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    modes = list(runs_by_mode)
    seqs = sorted({r["sequence"] for rs in runs_by_mode.values() for r in rs})[:max_sequences]
    if not seqs:
        return
    fig, axes = plt.subplots(len(seqs), 1, figsize=(10, 0.5 + 0.32 * len(modes) * len(seqs) + 0.3 * len(seqs)),
                             squeeze=False)
    for ax, seq in zip(axes[:, 0], seqs, strict=True):
        for row, mode in enumerate(modes):
            run = next((r for r in runs_by_mode[mode] if r["sequence"] == seq), None)
            if run is None:
                continue
            tl = run["timeline"]
            t, act, kind = np.array(tl["t"]), np.array(tl["active"]), np.array(tl["kind"])
            if t.size < 2:
                continue
            ax.fill_between(t, row - 0.45, row + 0.45, where=kind == 2, color="0.88", step="post", lw=0)
            ax.fill_between(t, row - 0.3, row + 0.3, where=act == 1, color="#c8553d", step="post", lw=0)
            ax.fill_between(t, row - 0.3, row + 0.3, where=act == 0, color="#3b6fb6", step="post", lw=0)
            for f in run["falls"]:
                ax.plot([f["t_s"]], [row], "kx", ms=8, mew=2)
        ax.set_yticks(range(len(modes)), [MODE_LABELS.get(m, m) for m in modes], fontsize=7)
        ax.set_ylim(-0.6, len(modes) - 0.4)
        ax.set_title(seq, fontsize=8, loc="left")
        ax.tick_params(axis="x", labelsize=7)
    axes[-1, 0].set_xlabel("time since RUN (s)   [blue pi_D, red pi_C, grey = dance segment, x = fall]")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


__all__ = ["TRACKING_ROWS", "markdown_tables", "plot_success", "plot_timelines", "switching_table", "tracking_table",
           "write_json"]
