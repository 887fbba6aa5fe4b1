"""Shared test fixtures: paths to the real captures in ../shared/data (skipped when absent)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pytest
from hypothesis import settings

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = ROOT.parent / "shared" / "data"
FIXTURES = ROOT / "fixtures"

# Property tests draw the same examples on every run and machine (a failure found once is found
# again); HYPOTHESIS_PROFILE=explore draws new ones.
settings.register_profile("repeatable", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repeatable"))


# The test being run, so that shared_file can insist on the marker that lets the fast set skip it.
_CURRENT: list[pytest.Item] = []


@pytest.fixture(autouse=True)
def _current_test(request: pytest.FixtureRequest):
    _CURRENT.append(request.node)
    yield
    _CURRENT.pop()


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if "shared_data" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.shared_data)


def shared_file(*parts: str) -> Path:
    """Path of a real capture under ../shared/data, or skip the test with the reason."""
    if _CURRENT and _CURRENT[-1].get_closest_marker("shared_data") is None:
        pytest.fail(f"{_CURRENT[-1].nodeid} reads ../shared/data but is not marked shared_data")
    path = SHARED_DATA.joinpath(*parts)
    if not path.exists():
        pytest.skip(
            f"real capture {path} not available (../shared/data is absent on a fresh clone)"
        )
    return path


@pytest.fixture
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip(f"{SHARED_DATA} not available (../shared/data is absent on a fresh clone)")
    return SHARED_DATA


# A report folder to look at: a small model trained on the fixture training takes and one fixture
# take (with known glitches) cleaned with it, as ``mocap-clean clean`` writes it.
@pytest.fixture(scope="session")
def report_folder(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """``SimpleNamespace(out, model, input)``: the report folder, the model folder, the input."""
    import shutil
    from types import SimpleNamespace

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
