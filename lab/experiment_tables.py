"""Tables and figures of experiment results: summaries over repeats, the wide and markdown tables,
the panels of the paper's Figure 2 and the irregular limits."""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from lab.experiment_plan import DEFAULT_MODE, EXPERIMENTS, PANEL_LETTERS, X_LABELS

_GROUP = ["experiment", "setting", "x", "limit", "method", "layout", "mode"]


def summarise(df: pd.DataFrame, columns: Iterable[str] = ("mse",)) -> pd.DataFrame:
    """Mean and standard deviation over repeats, per (experiment, setting, method, layout, mode).

    Parameters
    ----------
    df : pandas.DataFrame
        Rows of :func:`run_experiment`.
    columns : iterable of str
        Metrics to summarise.

    Returns
    -------
    pandas.DataFrame
        The group columns, ``repeats``, and ``<metric>_mean``, ``<metric>_std`` per metric.
    """
    cols = list(columns)
    g = df.groupby(_GROUP, dropna=False, sort=True)
    agg = g[cols].agg(["mean", "std"])
    agg.columns = [f"{c}_{s}" for c, s in agg.columns]
    agg.insert(0, "repeats", g.size())
    return agg.reset_index()


def wide_table(df: pd.DataFrame) -> pd.DataFrame:
    """One line per (experiment, setting, method, layout): the modes side by side, means over repeats.

    Parameters
    ----------
    df : pandas.DataFrame
        Rows of :func:`run_experiment`.

    Returns
    -------
    pandas.DataFrame
        Columns ``experiment, setting, method, layout, n_nodes, repeats``, then ``mse_<mode>`` (mean
        ± std as text) for every mode present, ``accuracy_<mode>`` and ``invalid_deg_<mode>`` for the
        tested modes, ``valid_changed_paper``, ``train_s`` and ``epochs`` (means).
    """
    keys = ["experiment", "setting", "x", "method", "layout"]
    rows = []
    for key, part in df.groupby(keys, dropna=False, sort=False):
        row: dict[str, Any] = dict(zip(keys, key, strict=True))
        row["n_nodes"] = int(part["n_nodes"].iloc[0])
        row["repeats"] = int(part["repeat"].nunique())
        for mode, m in part.groupby("mode", sort=False):
            row[f"mse_{mode}"] = f"{m['mse'].mean():.4f} ± {m['mse'].std(ddof=1):.4f}"
            if mode != "raw":
                row[f"accuracy_{mode}"] = f"{m['accuracy'].mean():.3f}"
            row[f"invalid_deg_{mode}"] = f"{m['invalid_mean_deg'].mean():.1f}"
            if mode in ("paper", "fit"):
                row["valid_changed"] = f"{m['valid_changed'].mean():.4f}"
        row["train_s"] = f"{part['train_s'].mean():.2f}"
        row["epochs"] = f"{part['epochs'].mean():.1f}"
        rows.append(row)
    out = pd.DataFrame(rows)
    order = {n: i for i, n in enumerate(EXPERIMENTS)}
    out = out.sort_values(
        ["experiment", "method", "layout", "x"],
        key=lambda c: c.map(order) if c.name == "experiment" else c,
    )
    first = ["experiment", "setting", "method", "layout", "n_nodes", "repeats"]
    by_mode = [
        f"{what}_{mode}"
        for what in ("mse", "accuracy", "invalid_deg")
        for mode in ("raw", "paper", "default", "fit")
        if f"{what}_{mode}" in out.columns
    ]
    rest = [c for c in ("valid_changed", "train_s", "epochs") if c in out.columns]
    return out[first + by_mode + rest].reset_index(drop=True).fillna("")


def to_markdown(table: pd.DataFrame) -> str:
    """A pipe table (GitHub markdown) of a small data frame, cells as text."""
    cols = [str(c) for c in table.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for row in table.itertuples(index=False):
        lines.append("| " + " | ".join(str(v) for v in row) + " |")
    return "\n".join(lines) + "\n"


_MODE_STYLE = {"raw": "-", "paper": "--", "default": ":", "fit": "-."}
_MODE_LABEL = {
    "raw": "raw response",
    "paper": "threshold + dichotomic",
    "default": f"default mode ({DEFAULT_MODE})",
    "fit": "fitted cone",
}


def _series(df: pd.DataFrame, name: str) -> list[tuple[str, str, pd.DataFrame]]:
    """(label, mode, rows) per line of a panel."""
    out = []
    keys = ["method", "layout"] if name == "nodes" else ["method"]
    for key, part in df.groupby(keys, sort=True):
        key = key if isinstance(key, tuple) else (key,)
        who = key[0] if name != "nodes" or key[0] == "som" else key[1]
        who = {"rigidmap": "Rigid Map", "som": "SOM 25×25"}.get(who, who)
        for mode, rows in part.groupby("mode", sort=False):
            out.append((who, str(mode), rows))
    return out


def plot_experiment(df: pd.DataFrame, name: str, ax: Any, metric: str = "mse") -> None:
    """Draw one panel: ``metric`` (mean ± std over repeats) against the swept value.

    Parameters
    ----------
    df : pandas.DataFrame
        Rows of one experiment.
    name : str
        The experiment (decides the x axis and the grouping of lines).
    ax : matplotlib.axes.Axes
    metric : str
        A column of :data:`COLUMNS`.
    """
    df = df[df["experiment"] == name]
    if name == "irregular":
        s = summarise(df, [metric])
        limits_ = list(dict.fromkeys(s["limit"]))
        width = 0.8 / max(1, len(limits_))
        combos = list(dict.fromkeys(zip(s["method"], s["mode"], strict=True)))
        for i, lim in enumerate(limits_):
            part = s[s["limit"] == lim].set_index(["method", "mode"]).reindex(combos)
            pos = np.arange(len(combos)) + (i - (len(limits_) - 1) / 2) * width
            ax.bar(
                pos,
                part[f"{metric}_mean"],
                width,
                yerr=part[f"{metric}_std"].fillna(0.0),
                label=lim,
                capsize=2,
            )
        ax.set_xticks(np.arange(len(combos)))
        ax.set_xticklabels([f"{m}\n{md}" for m, md in combos], fontsize=7)
        ax.set_yscale("log")
        ax.set_ylabel(f"{metric} against the ideal")
        ax.legend(fontsize=7)
        ax.set_title("irregular limits")
        return
    colours: dict[str, Any] = {}
    cycle = iter(__import__("matplotlib").rcParams["axes.prop_cycle"].by_key()["color"] * 3)
    series = _series(df, name)
    default = df[df["mode"] == "default"]
    # A default mode that ignores the map (the local boundary) gives one number per training set,
    # the same for every map: draw it once, in grey, rather than once per map.
    shared = (
        not default.empty
        and default.groupby(["limit", "n_train", "repeat"])[metric].nunique().max() == 1
    )
    if shared:
        series = [s for s in series if s[1] != "default"]
        series.append(("any map", "default", default))
        colours["any map"] = "0.45"
    for who, mode, rows in series:
        g = rows.groupby("x")[metric].agg(["mean", "std"]).sort_index()
        label = f"{who}, {_MODE_LABEL.get(mode, mode)}"
        if who not in colours:
            colours[who] = next(cycle)
        colour = colours[who]
        single = len(g) == 1
        ax.errorbar(
            g.index,
            g["mean"],
            yerr=g["std"].fillna(0.0),
            fmt="o" if single else ".",
            ls="none" if single else _MODE_STYLE.get(mode, "-"),
            color=colour,
            mfc="none" if mode == "paper" else None,
            capsize=2,
            lw=1.2,
            label=label,
        )
    if name in ("nodes", "patterns"):
        ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(X_LABELS[name])
    ax.set_ylabel(f"{metric} against the ideal (chord²)" if metric == "mse" else metric)
    ax.set_title(f"({PANEL_LETTERS.get(name, '')}) {name}")
    ax.grid(True, which="both", alpha=0.3)
    if name == "nodes":
        ax.legend(fontsize=6, ncol=3, loc="upper center", bbox_to_anchor=(0.5, -0.14))
    else:
        ax.legend(fontsize=6)


def write_figures(
    out: str | os.PathLike[str],
    names: Iterable[str] = EXPERIMENTS,
    *,
    figures: str | os.PathLike[str] | None = None,
) -> list[Path]:
    """Write ``<name>.png`` for each experiment whose table is in ``out``, and ``figure2.png``.

    Parameters
    ----------
    out : path
        Directory holding ``<name>.parquet``.
    names : iterable of str
        Experiments to draw.
    figures : path, optional
        Where to write the PNGs (created if missing); default ``out``.

    Returns
    -------
    list of Path
        The files written. ``figure2.png`` (the paper's four panels, 2×2) is written when the
        tables of ``range``, ``epochs``, ``nodes`` and ``patterns`` are all present.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out)
    fig_dir = out_dir if figures is None else Path(figures)
    fig_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    tables: dict[str, pd.DataFrame] = {}
    for n in EXPERIMENTS:
        path = out_dir / f"{n}.parquet"
        if path.exists():
            tables[n] = pd.read_parquet(path)
    for n in names:
        if n not in tables:
            continue
        size = {"irregular": (7.0, 5.0), "nodes": (6.5, 6.0)}.get(n, (6.0, 4.5))
        fig, ax = plt.subplots(figsize=size)
        plot_experiment(tables[n], n, ax)
        fig.tight_layout()
        fig.savefig(fig_dir / f"{n}.png", dpi=110)
        plt.close(fig)
        written.append(fig_dir / f"{n}.png")
    panels = ("range", "epochs", "nodes", "patterns")
    if all(p in tables for p in panels):
        fig, axes = plt.subplots(2, 2, figsize=(12.0, 10.5))
        for p, ax in zip(panels, axes.ravel(), strict=True):
            plot_experiment(tables[p], p, ax)
        fig.tight_layout()
        fig.savefig(fig_dir / "figure2.png", dpi=110)
        plt.close(fig)
        written.append(fig_dir / "figure2.png")
    return written
