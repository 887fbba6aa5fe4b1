"""A report folder to look at: a small model trained on the fixture training takes and one fixture
take (with known glitches) cleaned with it, as ``mocap-clean clean`` writes it."""

from __future__ import annotations

import shutil
from pathlib import Path
from types import SimpleNamespace

import pytest

FIXTURES = Path(__file__).resolve().parents[2] / "fixtures"


@pytest.fixture(scope="session")
def report_folder(tmp_path_factory: pytest.TempPathFactory) -> SimpleNamespace:
    """``SimpleNamespace(out, model, input)``: the report folder, the model folder, the input."""
    from mocap_clean.batch import clean_batch
    from mocap_clean.pipeline import train_model

    train = sorted((FIXTURES / "train").glob("*.bvh"))
    take = FIXTURES / "takes" / "take_01.bvh"
    if not train or not take.is_file():
        pytest.skip("fixtures missing (run fixtures/make_fixtures.py)")
    root = tmp_path_factory.mktemp("report")
    model = root / "model"
    train_model(train, model, max_patterns=600, jobs=1, progress=False,
                map_params={"n_nodes": 200, "max_epochs": 5})  # fmt: skip
    inputs = root / "takes"
    inputs.mkdir()
    shutil.copyfile(take, inputs / take.name)
    out = root / "out"
    result = clean_batch([inputs], model, out, workers=1, progress=False)
    assert result.n_failed == 0
    return SimpleNamespace(out=out, model=model, input=inputs / take.name)
