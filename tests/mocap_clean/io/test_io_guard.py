"""Every format writer refuses to write over the motion's own input, called directly too."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import FIXTURES, shared_file

from mocap_clean.errors import MocapError
from mocap_clean.io import read_motion, write_motion
from mocap_clean.io.bvh import read_bvh, write_bvh
from mocap_clean.io.c3d import read_c3d, write_c3d
from mocap_clean.io.tables import read_mot, read_table, write_mot, write_table
from rigidmap import quaternion as Q

CASES = [
    ("bvh/six_channels.bvh", read_bvh, write_bvh),
    ("c3d/rotations.c3d", read_c3d, write_c3d),
    ("tables/take_02_long.csv", read_table, write_table),
    ("tables/take_02_wide.csv", read_table, write_table),
]


def _refuses(src: Path, tmp_path: Path, read, write) -> None:
    path = tmp_path / src.name
    shutil.copyfile(src, path)
    before = path.read_bytes()
    motion = read(path)
    with pytest.raises(MocapError, match="refusing to write over the input file"):
        write(motion, path, overwrite=True)
    # Through a symlink too.
    link = tmp_path / f"link{src.suffix}"
    link.symlink_to(path)
    with pytest.raises(MocapError, match="refusing to write over the input file"):
        write(motion, link, overwrite=True)
    assert path.read_bytes() == before
    # Another path is fine.
    out = write(motion, tmp_path / f"out{src.suffix}")
    assert out.exists()


@pytest.mark.parametrize(("name", "read", "write"), CASES, ids=[c[0] for c in CASES])
def test_writers_refuse_their_input(tmp_path: Path, name: str, read, write) -> None:
    _refuses(FIXTURES / name, tmp_path, read, write)


@pytest.mark.shared_data
def test_mot_writer_refuses_its_input(tmp_path: Path) -> None:
    _refuses(
        Path(shared_file("tables", "opensim_subject02_running_ik.mot")),
        tmp_path,
        read_mot,
        write_mot,
    )


def test_write_motion_writes_the_format_its_name_says(tmp_path: Path) -> None:
    """A C3D motion written under a .parquet name is a table, read back with the same rotations;
    a suffix of another format, or of none, is refused and nothing is written."""
    c3d = read_motion(FIXTURES / "c3d" / "rotations.c3d")
    table = read_motion(write_motion(c3d, tmp_path / "x.parquet"))
    assert table.format == "table" and table.joint_names == c3d.joint_names
    assert np.array_equal(table.valid, c3d.valid)
    same = Q.angle(table.quaternions[c3d.valid], c3d.quaternions[c3d.valid])
    assert same.max() < 1e-9
    bvh = read_motion(FIXTURES / "bvh" / "six_channels.bvh")
    for name, words in (
        ("x.c3d", "cannot write a bvh motion as .c3d"),
        ("x.txt", "unknown file type"),
    ):
        with pytest.raises(MocapError, match=words) as err:
            write_motion(bvh, tmp_path / name)
        assert name in str(err.value)
        assert not (tmp_path / name).exists()
    assert write_motion(bvh, tmp_path / "y.csv").is_file()


def test_a_frame_selection_is_never_written_as_the_whole_c3d(tmp_path: Path) -> None:
    c3d = read_motion(FIXTURES / "c3d" / "rotations.c3d")
    half = c3d.select_frames(slice(0, c3d.n_frames // 2))
    for part in (half, half.replace_rotations([1], [1], half.quaternions[[1], 1])):
        with pytest.raises(MocapError, match="frame selection") as err:
            write_motion(part, tmp_path / "half.c3d")
        assert "half.c3d" in str(err.value)
        assert not (tmp_path / "half.c3d").exists()
    table = read_motion(write_motion(half, tmp_path / "half.parquet"))
    assert table.n_frames == half.n_frames
