"""What the experiments run: their names, the result columns, and the plan of tasks (settings ×
repeats × methods) of each; the running is :mod:`lab.experiments`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from rigidmap import layouts

#: Experiment names, in the order ``all`` runs them (the paper's panels a–d, then ours).
EXPERIMENTS = ("range", "epochs", "nodes", "patterns", "irregular")

#: What the ``default`` column evaluates: ``"local"``, the tool's local-boundary method fitted on the
#: same training patterns with the map's seed, or ``"map"``, the map's own correction (the
#: experiments train the paper's method, ``RigidMap()``). See :func:`default_correction`.
DEFAULT_MODE = "local"

#: The names :data:`DEFAULT_MODE` may take.
DEFAULT_MODES = ("local", "map")

#: The swept quantity of each experiment (the x axis of its panel).
X_LABELS = {
    "range": "cone range (swing half-angle, degrees)",
    "epochs": "training epochs (limit)",
    "nodes": "output nodes (on the data's hemisphere)",
    "patterns": "training patterns",
    "irregular": "limit",
}

PANEL_LETTERS = {"range": "a", "epochs": "b", "nodes": "c", "patterns": "d"}

#: Columns of every result table, in order.
COLUMNS = (
    "experiment",  # name
    "setting",  # label of the swept value
    "x",  # swept value (float; NaN for irregular)
    "limit",  # reference limit key (see limit_for)
    "method",  # rigidmap | som | fitted_cone
    "layout",  # node layout ("grid" for the SOM, "" for the fitted cone)
    "mode",  # raw | paper | default | fit
    "repeat",  # 0 … repeats−1
    "n_nodes",  # nodes of the trained map (0 for the fitted cone)
    "n_train",  # training patterns
    "n_test",  # test inputs (mixed, about half valid)
    "max_epochs",  # epoch limit
    "mse",  # MSE against the ideal, 4-D chord², sign-aligned (the paper's measure)
    "valid_mse",
    "invalid_mse",
    "mean_deg",  # mean rotation angle output → ideal, all inputs
    "valid_mean_deg",
    "valid_p95_deg",
    "invalid_mean_deg",
    "invalid_p95_deg",
    "accuracy",  # validity classification accuracy (NaN for raw: no test)
    "valid_changed",  # fraction of truly valid inputs whose output differs from the input
    "unresolved",  # fraction of inputs flagged invalid whose correction fails the test
    "invalid_residual_deg",  # mean over truly invalid inputs of the output's distance to the limit
    "invalid_excess_deg",  # mean over truly invalid inputs of angle(x, output) − angle(x, ideal)
    "threshold_deg",  # the map's global threshold (paper mode)
    "quantization_deg",  # mean angle training pattern → nearest weight
    "topographic_error",  # fraction of valid test inputs whose two nearest weights are not neighbours
    "node_coverage",  # fraction of nodes that are the nearest weight of some valid test input
    "epochs",  # epochs run (to convergence or the limit)
    "converged",  # training stopped because no usage winner changed
    "train_s",  # wall time of training (one thread), seconds
    "train_cpu_s",  # CPU time of training (this process), seconds: robust to a loaded machine
    "correct_s",  # wall time of this mode on the test set, seconds
    "params",  # JSON: the map's constructor parameters (seed excluded), or the fitted cone
)

MODES = ("raw", "paper", "default")


@dataclass(frozen=True)
class Task:
    """One trained map (or fitted cone) of one setting and repeat, scored in every mode.

    Attributes
    ----------
    experiment, setting : str
        Experiment name and the label of the swept value.
    x : float
        Swept value (NaN for ``irregular``).
    limit : str
        Key of the reference limit (:func:`limit_for`).
    method : str
        ``"rigidmap"``, ``"som"`` or ``"fitted_cone"``.
    layout : str
        Rigid Map layout (``"grid"`` for the SOM, ``""`` for the cone).
    n_nodes : int or None
        Requested nodes for ``osphere``/``superfib`` (None: the map's default or the polytope's).
    n_train, n_test : int
        Training patterns and test inputs.
    max_epochs : int or None
        Epoch limit (None: the map's default).
    repeat, seed : int
        Repeat index and the run's base seed.
    default_mode : str
        What the ``default`` column evaluates (:data:`DEFAULT_MODE`).
    """

    experiment: str
    setting: str
    x: float
    limit: str
    method: str
    layout: str
    n_nodes: int | None
    n_train: int
    n_test: int
    max_epochs: int | None
    repeat: int
    seed: int
    default_mode: str = DEFAULT_MODE
    params: tuple[tuple[str, Any], ...] = field(default=())

    def cost(self) -> float:
        """Rough relative cost, to start the longest tasks first."""
        nodes = float(self.n_nodes or 2000)
        if self.method == "som":
            nodes = 625.0 * 4.0  # winner search by weight over every node, per update
        if self.method == "fitted_cone":
            nodes = 1.0
        return nodes * self.n_train * float(self.max_epochs or 30) + 2e6 * self.n_test / 1e4


def _sizes(quick: bool) -> dict[str, Any]:
    if quick:
        return {
            "n_train": 800,
            "n_test": 2000,
            "ranges": (30.0, 90.0, 150.0),
            "epochs": (1, 3, 8),
            "patterns": (300, 1000, 3000),
            "osphere": (120, 500, 2000),
            "superfib": (120, 500, 2000),
            "polytopes": ("600cell", "union720"),
            "irregular": ("ellipse", "union"),
            "max_epochs": 8,
        }
    return {
        "n_train": 2000,
        "n_test": 10_000,
        "ranges": (30.0, 45.0, 60.0, 90.0, 120.0, 150.0),
        "epochs": (1, 2, 3, 5, 10, 20, 30, 50),
        "patterns": (500, 1000, 2000, 4000, 6000),
        "osphere": (120, 250, 500, 1000, 2000, 5000, 10_000),
        "superfib": (120, 250, 500, 1000, 2000, 5000, 10_000),
        "polytopes": ("600cell", "120cell", "union720", "rectified600"),
        "irregular": ("cone:90", "ellipse", "union"),
        "max_epochs": None,
    }


def plan(
    name: str,
    *,
    repeats: int,
    quick: bool = False,
    seed: int = 0,
    default_mode: str = DEFAULT_MODE,
) -> list[Task]:
    """The tasks of one experiment (``name`` in :data:`EXPERIMENTS`).

    Parameters
    ----------
    name : str
        Experiment name.
    repeats : int
        Repeats per setting (≥ 1).
    quick : bool
        Reduced sizes (fewer settings, 1,000 training patterns, 2,000 test inputs, ≤ 10 epochs,
        ≤ 2,000 nodes).
    seed : int
        Base seed of the run.
    default_mode : str
        What the ``default`` column evaluates.

    Returns
    -------
    list of Task
    """
    if name not in EXPERIMENTS:
        raise ValueError(f"Unknown experiment {name!r}; expected one of {', '.join(EXPERIMENTS)}.")
    if int(repeats) != repeats or repeats < 1:
        raise ValueError(f"Expected `repeats` to be a positive integer, got {repeats!r}.")
    if default_mode not in DEFAULT_MODES:
        raise ValueError(
            f"Unknown default mode {default_mode!r}; expected one of "
            f"{', '.join(map(repr, DEFAULT_MODES))}."
        )
    s = _sizes(quick)
    base = {
        "experiment": name,
        "n_train": s["n_train"],
        "n_test": s["n_test"],
        "max_epochs": s["max_epochs"],
        "seed": int(seed),
        "default_mode": default_mode,
        "limit": "cone:90",
        "n_nodes": None,
    }
    rigid = {"method": "rigidmap", "layout": "superfib"}
    som = {"method": "som", "layout": "grid"}
    cone = {"method": "fitted_cone", "layout": ""}
    settings: list[dict[str, Any]] = []
    if name == "range":
        for r in s["ranges"]:
            for m in (rigid, som):
                settings.append({**m, "setting": f"{r:g}", "x": r, "limit": f"cone:{r:g}"})
    elif name == "epochs":
        for e in s["epochs"]:
            for m in (rigid, som):
                settings.append({**m, "setting": f"{e}", "x": float(e), "max_epochs": e})
    elif name == "nodes":
        for lay in s["polytopes"]:
            n = layouts.count(lay, hemisphere=True)
            settings.append({**rigid, "layout": lay, "setting": f"{lay}", "x": float(n)})
        for lay in ("osphere", "superfib"):
            for n in s[lay]:
                settings.append(
                    {**rigid, "layout": lay, "setting": f"{lay}:{n}", "x": float(n), "n_nodes": n}
                )
        settings.append({**som, "setting": "som", "x": 625.0})
    elif name == "patterns":
        for n in s["patterns"]:
            for m in (rigid, som):
                settings.append({**m, "setting": f"{n}", "x": float(n), "n_train": n})
    else:  # irregular
        for key in s["irregular"]:
            for m in (rigid, som, cone):
                settings.append({**m, "setting": key, "x": math.nan, "limit": key})
    return [Task(**{**base, **st, "repeat": rep}) for st in settings for rep in range(repeats)]
