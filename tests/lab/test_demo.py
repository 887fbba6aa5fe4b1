"""The lab bench's demo (``lab.demo``): the paper's method on a 90° cone, quick run."""

from __future__ import annotations

import pytest

from lab import demo


@pytest.mark.slow
def test_demo_quick_prints_its_checks(capsys) -> None:
    rows = demo.main(["--quick"])
    out = capsys.readouterr().out
    assert "Checks:" in out and "hemisphere vs whole sphere" in out
    assert len(rows) == 5
    for r in rows:
        assert r.dich["mse"] < r.raw["mse"]
        # The ≥ 98 % check is for the full run (2000 patterns); 500 patterns cover less.
        assert r.dich_unchanged >= 0.9
        assert r.raw_unchanged < 0.05
        assert 0.75 < r.accuracy <= 1.0
    assert rows[0].dich_unchanged >= 0.98  # the default map
