"""lab.evaluation.paper_models: the paper's method on a local model set's maps, only when those
maps are the ones ``ModelSet.train(method="paper")`` trains."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import FIXTURES

from lab.evaluation import paper_models
from mocap_clean import ModelSet, read_motion

MAP = {"n_nodes": 120, "max_epochs": 4, "map_patterns": None}


@pytest.fixture(scope="module")
def train() -> list:
    return [read_motion(p) for p in sorted((FIXTURES / "train").glob("*.bvh"))[:2]]


def test_paper_models_are_the_paper_methods_training(train) -> None:
    local = ModelSet.train(train, method="local", n_jobs=1, seed=0, **MAP)
    derived = paper_models(local)
    paper = ModelSet.train(train, method="paper", n_jobs=1, seed=0, **MAP)
    assert derived.joint_names == paper.joint_names
    for name in paper.joint_names:
        a, b = derived[name].map, paper[name].map
        assert a.boundary_ is None
        np.testing.assert_array_equal(a.weights_, b.weights_)
        assert a.threshold_ == b.threshold_


def test_paper_models_refuse_the_local_methods_own_map(train) -> None:
    # The local method's default map (250 nodes, 10 epochs, weights from 1,000 patterns) is not
    # the paper's (2,000 nodes, 30 epochs, every pattern).
    local = ModelSet.train(train, method="local", n_jobs=1, seed=0, n_nodes=120)
    with pytest.raises(ValueError, match="max_epochs"):
        paper_models(local)
