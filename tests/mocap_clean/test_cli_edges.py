"""The command line at its edges: every bad input ends in one line and the documented exit code,
output folders are checked before any work, and the options users reach for (frame and time
ranges, --include-root, joint aliases, --overwrite between configurations) do what they say."""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import FIXTURES, ROOT
from hypothesis import example, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from mocap_clean import cli, read_motion
from mocap_clean.errors import ConfigError, MocapError
from mocap_clean.io.aliases import read_aliases
from mocap_clean.io.atomic import check_writable_folder
from mocap_clean.io.c3d.structure import check_c3d_structure
from mocap_clean.motion import FrameRange
from mocap_clean.pipeline import load_pipeline

SMALL = ["--nodes", "60", "--epochs", "2", "--max-patterns", "200", "--jobs", "1"]
TAKE = FIXTURES / "takes" / "take_01.bvh"
C3D = FIXTURES / "c3d" / "rotations.c3d"

runner = CliRunner()


def invoke(*args: str | Path):
    return runner.invoke(cli.app, [str(a) for a in args])


def _lines(text: str) -> list[str]:
    """The lines of stderr that are messages (progress bars drawn on stderr are not)."""
    return [ln for ln in text.splitlines() if ln.strip() and "━" not in ln]


def one_line(result, code: int) -> str:
    """The one message line of a command that ended with ``code``, without a traceback."""
    assert result.exception is None or isinstance(result.exception, SystemExit), (
        result.exception,
        result.output,
    )
    assert "Traceback" not in result.stdout + result.stderr
    assert result.exit_code == code, (result.exit_code, result.output)
    lines = _lines(result.stderr)
    assert len(lines) == 1, result.stderr
    return lines[0]


def _rename(text: str, renames: dict[str, str]) -> str:
    out = []
    for line in text.splitlines(keepends=True):
        words = line.split()
        if len(words) == 2 and words[0] in ("ROOT", "JOINT") and words[1] in renames:
            line = line.replace(words[1], renames[words[1]])
        out.append(line)
    return "".join(out)


# ------------------------------------------------------------------------------ inputs
@pytest.fixture(scope="module")
def bad(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The bad inputs, each made here from a good fixture."""
    d = tmp_path_factory.mktemp("bad")
    text = TAKE.read_text()
    (d / "trunc.bvh").write_text(text[: len(text) // 2])
    lines = text.splitlines(keepends=True)
    row = next(i for i, ln in enumerate(lines) if ln.startswith("Frame Time")) + 5
    lines[row] = lines[row].replace(" ", " abc ", 1)
    (d / "malformed.bvh").write_text("".join(lines))
    # a C3D whose segment 3 at frame 10 holds a reflection, not a rotation (determinant -1)
    info = check_c3d_structure(C3D)
    data = bytearray(C3D.read_bytes())
    n = info["frames"] * info["rotation_segments"] * 16
    off = info["rotation_offset"]
    poses = np.frombuffer(data, "<f4", count=n, offset=off).copy().reshape(info["frames"], -1, 16)
    poses[10, 3, [0, 1, 2]] *= -1.0
    data[off : off + poses.nbytes] = poses.tobytes()
    (d / "damaged.c3d").write_bytes(bytes(data))
    table = (FIXTURES / "tables" / "take_02_long.csv").read_text().splitlines()

    def with_row(values: list[str], name: str) -> Path:
        rows = list(table)
        cells = rows[40].split(",")
        cells[4:8] = values
        rows[40] = ",".join(cells)
        (d / name).write_text("\n".join(rows) + "\n")
        return d / name

    with_row(["0", "0", "0", "0"], "zero.csv")
    with_row(["inf", "0", "0", "0"], "inf.csv")
    with_row(["nan", "0.1", "0.2", "0.3"], "nan.csv")
    (d / "bad.toml").write_text("[train\ninputs = [\n")
    (d / "afile").write_text("a regular file, where a folder is expected\n")
    (d / "other.bvh").write_text(
        _rename((FIXTURES / "train" / "train_01.bvh").read_text(), _all_joints_renamed())
    )
    (d / "unwritable.toml").write_text(
        f'[train]\ninputs = ["{FIXTURES / "train"}"]\nmodel = "{d / "afile" / "model"}"\n'
        f'[clean]\ninputs = ["{TAKE}"]\nout = "{d / "afile" / "cleaned"}"\n'
    )
    return {p.stem if p.suffix != ".toml" else p.name: p for p in d.iterdir()} | {
        "missing": d / "missing.bvh",
        "dir": d,
    }


def _all_joints_renamed() -> dict[str, str]:
    motion = read_motion(FIXTURES / "train" / "train_01.bvh")
    return {name: f"X{name}" for name in motion.joint_names}


@pytest.fixture(scope="module")
def model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    target = tmp_path_factory.mktemp("edge_model") / "model"
    result = invoke("train", FIXTURES / "train", "--out", target, *SMALL)
    assert result.exit_code == 0, result.output
    return target


@pytest.fixture(scope="module")
def other_model(bad: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A model of a skeleton whose every joint has another name."""
    target = tmp_path_factory.mktemp("other_model") / "model"
    result = invoke("train", bad["other"], "--out", target, *SMALL)
    assert result.exit_code == 0, result.output
    return target


# ------------------------------------------------------------------ every bad input, one line
Args = Callable[[dict[str, Path], Path, Path, Path], list]

# (id, arguments from (bad inputs, model, model of another skeleton, a fresh folder), exit code,
# text the line holds)
CASES: list[tuple[str, Args, int, str]] = [
    ("inspect-missing", lambda b, m, o, t: ["inspect", b["missing"]], 2, "missing.bvh"),
    ("inspect-truncated", lambda b, m, o, t: ["inspect", b["trunc"]], 2, "trunc.bvh:"),
    ("inspect-malformed", lambda b, m, o, t: ["inspect", b["malformed"]], 2, "malformed.bvh:"),
    ("inspect-read-option", lambda b, m, o, t: ["inspect", TAKE, "--read-option", "bvh.foo=1"],
     2, "unknown reader option 'foo'"),
    ("inspect-zero-norm", lambda b, m, o, t: ["inspect", b["zero"]], 2, "zero-norm quaternion"),
    ("inspect-inf", lambda b, m, o, t: ["inspect", b["inf"]], 2, "inf.csv"),
    ("inspect-bad-tree-toml",
     lambda b, m, o, t: ["inspect", C3D, "--read-option", f"c3d.tree={b['bad.toml']}"],
     2, "not valid TOML"),
    ("inspect-bad-range", lambda b, m, o, t: ["inspect", TAKE, "--frames", "900:100"],
     2, "empty range"),
    ("train-missing", lambda b, m, o, t: ["train", b["missing"], "--out", t / "m", *SMALL],
     2, "missing.bvh"),
    ("train-truncated", lambda b, m, o, t: ["train", b["trunc"], "--out", t / "m", *SMALL],
     2, "trunc.bvh:"),
    ("train-malformed", lambda b, m, o, t: ["train", b["malformed"], "--out", t / "m", *SMALL],
     2, "malformed.bvh:"),
    ("train-read-option",
     lambda b, m, o, t: ["train", TAKE, "--out", t / "m", "--read-option", "c3d.knd=angles"],
     2, "unknown reader option 'knd'"),
    ("train-zero-norm", lambda b, m, o, t: ["train", b["zero"], "--out", t / "m", *SMALL],
     2, "zero-norm quaternion"),
    ("train-unwritable", lambda b, m, o, t: ["train", TAKE, "--out", b["afile"] / "m", *SMALL],
     2, "is a file, not a folder"),
    ("train-two-skeletons",
     lambda b, m, o, t: ["train", TAKE, b["other"], "--out", t / "m", *SMALL],
     2, "11 of 11 joints differ"),
    ("train-bad-tree-toml",
     lambda b, m, o, t: ["train", C3D, "--out", t / "m", "--read-option",
                         f"c3d.tree={b['bad.toml']}"], 2, "not valid TOML"),
    ("train-frames-past-the-end",
     lambda b, m, o, t: ["train", TAKE, "--out", t / "m", "--frames", "5000:", *SMALL],
     2, "holds no frame"),
    ("clean-missing", lambda b, m, o, t: ["clean", b["missing"], "--model", m, "--out", t],
     2, "missing.bvh"),
    ("clean-truncated", lambda b, m, o, t: ["clean", b["trunc"], "--model", m, "--out", t],
     2, "trunc.bvh"),
    ("clean-malformed", lambda b, m, o, t: ["clean", b["malformed"], "--model", m, "--out", t],
     2, "malformed.bvh"),
    ("clean-damaged-c3d", lambda b, m, o, t: ["clean", b["damaged"], "--model", m, "--out", t],
     2, "damaged.c3d"),
    ("clean-read-option",
     lambda b, m, o, t: ["clean", TAKE, "--model", m, "--out", t, "--read-option", "kind=angles"],
     2, "--read-option"),
    ("clean-unwritable",
     lambda b, m, o, t: ["clean", TAKE, "--model", m, "--out", b["afile"] / "out"],
     2, "is a file, not a folder"),
    ("clean-other-skeleton", lambda b, m, o, t: ["clean", TAKE, "--model", o, "--out", t],
     2, "is for another skeleton: 11 of 11 joints differ"),
    ("clean-zero-norm", lambda b, m, o, t: ["clean", b["zero"], "--model", m, "--out", t],
     2, "zero-norm quaternion"),
    ("clean-bad-aliases-toml",
     lambda b, m, o, t: ["clean", TAKE, "--model", m, "--out", t, "--aliases", b["bad.toml"]],
     2, "not valid TOML"),
    ("clean-bad-alias", lambda b, m, o, t: ["clean", TAKE, "--model", m, "--out", t,
                                            "--alias", "LeftFoot"], 2, "TAKE=MODEL"),
    ("clean-frames-and-time", lambda b, m, o, t: ["clean", TAKE, "--model", m, "--out", t,
                                                  "--frames", "1:5", "--time", "0:1"],
     2, "not both"),
    ("report-missing", lambda b, m, o, t: ["report", t / "nothing"], 2, "not found"),
    ("run-bad-toml", lambda b, m, o, t: ["run", b["bad.toml"]], 2, "not valid TOML"),
    ("run-unwritable", lambda b, m, o, t: ["run", b["unwritable.toml"]],
     2, "is a file, not a folder"),
    ("experiment-unwritable",
     lambda b, m, o, t: ["experiment", "nodes", "--quick", "--out", b["afile"] / "exp"],
     2, "is a file, not a folder"),
]  # fmt: skip
READER_CASES: list[tuple[str, Args, int, str]] = [
    ("inspect-damaged-c3d", lambda b, m, o, t: ["inspect", b["damaged"]], 2, "damaged.c3d"),
    ("train-damaged-c3d", lambda b, m, o, t: ["train", b["damaged"], "--out", t / "m", *SMALL],
     2, "damaged.c3d"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("args", "code", "text"),
    [pytest.param(a, c, x, id=i) for i, a, c, x in [*CASES, *READER_CASES]],
)
def test_bad_input_gives_one_line_and_exit_2(
    bad: dict[str, Path],
    model: Path,
    other_model: Path,
    tmp_path: Path,
    args: Args,
    code: int,
    text: str,
) -> None:
    line = one_line(invoke(*args(bad, model, other_model, tmp_path / "out")), code)
    assert line.startswith("error: "), line
    assert text in line, line


def test_report_plots_into_a_file_is_refused_before_reading(
    bad: dict[str, Path], model: Path, tmp_path: Path
) -> None:
    assert invoke("clean", TAKE, "--model", model, "--out", tmp_path / "out").exit_code == 0
    line = one_line(invoke("report", tmp_path / "out", "--plots", bad["afile"] / "plots"), 2)
    assert "plots folder" in line and "is a file" in line


def test_a_nan_component_is_a_gap_not_an_error(bad: dict[str, Path]) -> None:
    """A NaN in a quaternion table is a gap by the tables' convention (read, reported)."""
    result = invoke("inspect", bad["nan"], "--json")
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["gaps"] == 1


def test_a_batch_with_one_bad_file_goes_on_and_exits_1(
    bad: dict[str, Path], model: Path, tmp_path: Path
) -> None:
    folder = tmp_path / "takes"
    folder.mkdir()
    shutil.copy(TAKE, folder / "good.bvh")
    shutil.copy(bad["trunc"], folder / "trunc.bvh")
    result = invoke("clean", folder, "--model", model, "--out", tmp_path / "out")
    line = one_line(result, 1)
    assert line.startswith("failed: ") and "trunc.bvh" in line
    assert "1 cleaned" in result.stdout


# -------------------------------------------------------------------- another skeleton
def test_a_few_differing_joints_are_named_with_the_alias_that_maps_them(
    model: Path, tmp_path: Path
) -> None:
    take = tmp_path / "renamed.bvh"
    take.write_text(_rename(TAKE.read_text(), {"LeftFoot": "LFoot"}))
    line = one_line(invoke("clean", take, "--model", model, "--out", tmp_path / "a"), 2)
    assert "skeleton does not match the model" in line and str(model) in line
    assert "missing LeftFoot; extra LFoot" in line and "--alias LFoot=LeftFoot" in line

    result = invoke("clean", take, "--model", model, "--out", tmp_path / "b", "--alias",
                    "LFoot=LeftFoot")  # fmt: skip
    assert result.exit_code == 0, result.output
    frames = pd.read_parquet(tmp_path / "b" / "frames.parquet")
    assert "LeftFoot" in set(frames["joint"])  # the reports use the model's names

    table = tmp_path / "aliases.csv"
    table.write_text("take,model\n# the take calls the foot LFoot\nLFoot,LeftFoot\n")
    result = invoke("clean", take, "--model", model, "--out", tmp_path / "c", "--aliases", table)
    assert result.exit_code == 0, result.output
    assert (tmp_path / "c" / "renamed.bvh").read_text() == (
        tmp_path / "b" / "renamed.bvh"
    ).read_text()


def test_alias_tables(tmp_path: Path) -> None:
    toml = tmp_path / "a.toml"
    toml.write_text('LeftHandIndex1 = "LeftFingerBase"\n')
    assert read_aliases(toml) == {"LeftHandIndex1": "LeftFingerBase"}
    toml.write_text('[aliases]\nLeftHandIndex1 = "LeftFingerBase"\nRThumb = "RightThumb"\n')
    assert read_aliases(toml) == {"LeftHandIndex1": "LeftFingerBase", "RThumb": "RightThumb"}
    bad = tmp_path / "b.csv"
    bad.write_text("a,b\nc\n")
    with pytest.raises(ConfigError, match=r"b\.csv:2: expected two names"):
        read_aliases(bad)
    bad.write_text("a,b\na,c\n")
    with pytest.raises(ConfigError, match="two aliases"):
        read_aliases(bad)


# ------------------------------------------------------------------------- frame ranges
def test_frame_range_is_half_open_and_zero_based() -> None:
    motion = read_motion(TAKE)  # 300 frames at 60 Hz
    assert FrameRange.parse("100:200").indices(motion) == slice(100, 200)
    assert FrameRange.parse("100:").indices(motion) == slice(100, 300)
    assert FrameRange.parse(":5000").indices(motion) == slice(0, 300)  # past the end: the end
    dt = motion.frame_time
    # frames whose time t satisfies 1 <= t < 2: the frame at exactly 1 s is in, at 2 s is out
    span = FrameRange.parse("1:2", "seconds").indices(motion)
    times = np.arange(motion.n_frames) * dt
    expected = np.flatnonzero((times >= 1 - 1e-9) & (times < 2 - 1e-9))
    assert (span.start, span.stop) == (expected[0], expected[-1] + 1)
    for text, message in [
        ("5", "START:STOP"),
        ("a:b", "numbers"),
        ("9:3", "empty range"),
        ("-1:3", "0 or more"),
        ("1.5:3", "whole numbers"),
    ]:
        with pytest.raises(ConfigError, match=message):
            FrameRange.parse(text)
    with pytest.raises(MocapError, match="holds no frame"):
        FrameRange.parse("300:").indices(motion)


def test_clean_a_range_changes_only_that_range_and_keeps_every_frame(
    model: Path, tmp_path: Path
) -> None:
    whole = invoke("clean", TAKE, "--model", model, "--out", tmp_path / "all")
    assert whole.exit_code == 0, whole.output
    all_frames = pd.read_parquet(tmp_path / "all" / "frames.parquet")
    fixed = sorted(set(all_frames.loc[all_frames["corrected"], "frame"]))
    assert fixed, "the fixture take has glitches to correct"
    start, stop = fixed[0] + 1, fixed[-1]  # a range that leaves some corrections outside
    result = invoke("clean", TAKE, "--model", model, "--out", tmp_path / "part", "--frames",
                    f"{start}:{stop}")  # fmt: skip
    assert result.exit_code == 0, result.output
    frames = pd.read_parquet(tmp_path / "part" / "frames.parquet")
    assert frames["frame"].min() == start and frames["frame"].max() == stop - 1
    original = TAKE.read_text().splitlines()
    cleaned = (tmp_path / "part" / TAKE.name).read_text().splitlines()
    assert len(cleaned) == len(original)  # every frame written
    first = next(i for i, ln in enumerate(original) if ln.startswith("Frame Time")) + 1
    changed = {i - first for i, (a, b) in enumerate(zip(original, cleaned, strict=True)) if a != b}
    assert changed and min(changed) >= start and max(changed) < stop
    assert set(frames.loc[frames["corrected"], "frame"]) <= set(range(start, stop))


def test_train_on_a_range_records_it_and_trains_on_it_only(tmp_path: Path) -> None:
    result = invoke("train", TAKE, "--out", tmp_path / "m", "--frames", "50:150", "--json", *SMALL)
    assert result.exit_code == 0, result.output
    info = json.loads(result.stdout)
    assert {j["training_frames"] for j in info["joints"].values()} == {100}
    manifest = json.loads((tmp_path / "m" / "manifest.json").read_text())
    assert manifest["training"]["frames"] == "50:150"


def test_inspect_a_time_range() -> None:
    motion = read_motion(TAKE)
    span = FrameRange.parse("1:2", "seconds").indices(motion)
    data = json.loads(invoke("inspect", TAKE, "--time", "1:2", "--json").stdout)
    assert data["frames"] == span.stop - span.start
    assert data["range"] == f"{span.start}:{span.stop}"
    assert data["file_frames"] == motion.n_frames


# ------------------------------------------------------------------------- include-root
def test_include_root_and_the_message_that_points_to_it(tmp_path: Path) -> None:
    # a wide table has no hierarchy: every joint is a root, as in Plug-in-Gait angle files
    wide = tmp_path / "angles.csv"
    shutil.copy(FIXTURES / "tables" / "take_02_wide.csv", wide)
    line = one_line(invoke("train", wide, "--out", tmp_path / "m", *SMALL), 2)
    assert "--include-root" in line
    result = invoke("train", wide, "--out", tmp_path / "m", "--include-root", "--json", *SMALL)
    assert result.exit_code == 0, result.output
    assert "Hips" in json.loads(result.stdout)["joints"]


# ------------------------------------------------------------------------------ overwrite
def test_a_clean_with_other_settings_into_the_same_folder_needs_overwrite(
    model: Path, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    assert invoke("clean", TAKE, "--model", model, "--out", out).exit_code == 0
    before = (out / TAKE.name).read_bytes()
    line = one_line(invoke("clean", TAKE, "--model", model, "--out", out, "--halvings", "8"), 2)
    assert "another model or settings" in line and "--overwrite" in line
    assert "1 cleaned file" in line
    assert (out / TAKE.name).read_bytes() == before  # nothing replaced
    result = invoke("clean", TAKE, "--model", model, "--out", out, "--halvings", "8",
                    "--overwrite")  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "replaced 1 cleaned file" in result.stdout
    # the same model and settings again: up to date, no --overwrite needed
    again = invoke("clean", TAKE, "--model", model, "--out", out, "--halvings", "8")
    assert again.exit_code == 0, again.output
    assert "1 up to date" in again.stdout and "replaced" not in again.stdout


# ----------------------------------------------------------------------------------- gaps
def test_inspect_and_report_count_the_same_gaps(tmp_path: Path) -> None:
    """The fixture C3D has gaps in its roots and elsewhere: inspect gives both counts, and its
    non-root count is what report counts for a model of the default joints."""
    data = json.loads(invoke("inspect", C3D, "--json").stdout)
    root_gaps = sum(j["gaps"] for j in data["joints"] if j["parent"] is None)
    assert root_gaps > 0 and data["gaps"] > root_gaps
    assert data["gaps_non_root"] == data["gaps"] - root_gaps
    assert invoke("train", C3D, "--out", tmp_path / "m", *SMALL).exit_code == 0
    assert invoke("clean", C3D, "--model", tmp_path / "m", "--out", tmp_path / "o").exit_code == 0
    report = json.loads(invoke("report", tmp_path / "o", "--json").stdout)
    assert sum(row["gaps"] for row in report["files"]) == data["gaps_non_root"]
    text = invoke("inspect", C3D).stdout
    assert "gaps, all joints" in text and "non-root joints" in text


# ------------------------------------------------------------------------ writable folders
def test_writable_folder_checks(tmp_path: Path) -> None:
    afile = tmp_path / "afile"
    afile.write_text("x")
    with pytest.raises(MocapError, match="is a file, not a folder"):
        check_writable_folder(afile)
    with pytest.raises(MocapError, match=r"cannot create the output folder: .*afile is a file"):
        check_writable_folder(afile / "a" / "b")
    assert check_writable_folder(tmp_path / "new" / "deeper") == tmp_path / "new" / "deeper"
    assert not (tmp_path / "new").exists()  # checked, not created
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]  # the probe left nothing


def _read_only_mount_works() -> bool:
    if sys.platform != "linux" or shutil.which("unshare") is None:
        return False
    probe = subprocess.run(
        ["unshare", "-m", "sh", "-c", "mount --bind /tmp /tmp && mount -o remount,bind,ro /tmp"],
        capture_output=True,
    )
    return probe.returncode == 0


@pytest.mark.skipif(not _read_only_mount_works(), reason="needs unshare and bind mounts")
def test_train_into_a_read_only_folder_fails_before_training(tmp_path: Path) -> None:
    """A folder on a read-only mount (what chmod cannot give when the tests run as root):
    train refuses in one line before reading or training anything."""
    locked = tmp_path / "locked"
    locked.mkdir()
    script = (
        f"mount --bind {locked} {locked} && mount -o remount,bind,ro {locked} && "
        f"exec {sys.executable} -m mocap_clean train {FIXTURES / 'train'} "
        f"--out {locked / 'model'} {' '.join(SMALL)}"
    )
    done = subprocess.run(
        ["unshare", "-m", "sh", "-c", script],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
        timeout=120,
    )
    assert done.returncode == 2, done.stderr
    lines = _lines(done.stderr)
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert "cannot write the model folder" in lines[0] and "read-only file system" in lines[0]
    assert "training" not in done.stderr


# ------------------------------------------------------------------------------ pipelines
def test_pipeline_ranges_and_aliases(tmp_path: Path) -> None:
    (tmp_path / "aliases.csv").write_text("LFoot,LeftFoot\n")
    pipe = tmp_path / "p.toml"
    pipe.write_text(
        '[train]\ninputs = ["t"]\nmodel = "m"\nexclude_root = false\nframes = "10:"\n'
        '[clean]\ninputs = ["c"]\nout = "o"\ntime = "0.5:1.5"\naliases = "aliases.csv"\n'
    )
    p = load_pipeline(pipe)
    assert p.train.frames == FrameRange(10, None, "frames") and not p.train.exclude_root
    assert p.clean.frames == FrameRange(0.5, 1.5, "seconds")
    assert p.clean.aliases == {"LFoot": "LeftFoot"}
    pipe.write_text(
        '[clean]\ninputs = ["c"]\nout = "o"\nmodel = "m"\naliases = { LFoot = "LeftFoot" }\n'
    )
    assert load_pipeline(pipe).clean.aliases == {"LFoot": "LeftFoot"}
    pipe.write_text(
        '[clean]\ninputs = ["c"]\nout = "o"\nmodel = "m"\nframes = "1:2"\ntime = "1:2"\n'
    )
    with pytest.raises(ConfigError, match=r"\[clean\] time: give frames or time, not both"):
        load_pipeline(pipe)
    pipe.write_text('[clean]\ninputs = ["c"]\nout = "o"\nmodel = "m"\nframes = "x"\n')
    with pytest.raises(ConfigError, match=r"\[clean\] frames: expects START:STOP"):
        load_pipeline(pipe)


def test_pipeline_with_an_unwritable_clean_folder_does_not_train(
    bad: dict[str, Path], tmp_path: Path
) -> None:
    pipe = tmp_path / "p.toml"
    pipe.write_text(
        f'[train]\ninputs = ["{FIXTURES / "train"}"]\nmodel = "{tmp_path / "m"}"\n'
        f'[clean]\ninputs = ["{TAKE}"]\nout = "{bad["afile"] / "o"}"\n'
    )
    line = one_line(invoke("run", pipe), 2)
    assert "cannot create the output folder" in line
    assert not (tmp_path / "m").exists()


@settings(max_examples=200, deadline=None)
@given(
    n=st.integers(1, 300),
    rate=st.sampled_from([24.0, 30.0, 50.0, 59.94, 60.0, 85.0, 120.0]),
    a=st.floats(0, 6, allow_nan=False),
    length=st.floats(0.001, 6, allow_nan=False),
)
@example(n=10, rate=24.0, a=1e-10, length=1.0)  # starts just after frame 0: frame 0 is outside
def test_time_range_holds_exactly_the_frames_in_it(n: int, rate: float, a: float, length: float):
    """Frame i is in ``--time a:b`` when a <= i / rate < b (half-open), a frame time within
    1e-9 of a frame of an end counting as at that end."""
    motion = dataclasses.replace(_TAKE_MOTION.select_frames(slice(0, n)), frame_time=1.0 / rate)
    b = a + length
    t = np.arange(n) / rate
    tol = 1e-9 / rate
    inside = np.flatnonzero((t >= a - tol) & (t < b - tol))
    r = FrameRange(a, b, "seconds")
    if not inside.size:
        with pytest.raises(MocapError, match="holds no frame"):
            r.indices(motion)
        return
    span = r.indices(motion)
    assert (span.start, span.stop) == (inside[0], inside[-1] + 1)


_TAKE_MOTION = read_motion(TAKE)


@pytest.mark.parametrize("name", ["trunc", "malformed", "zero"])
def test_clean_says_what_inspect_says_of_a_bad_file(
    bad: dict[str, Path], model: Path, tmp_path: Path, name: str
) -> None:
    """One bad file: the same line (file:line: problem) and exit code under both commands."""
    seen = one_line(invoke("inspect", bad[name]), 2)
    assert one_line(invoke("clean", bad[name], "--model", model, "--out", tmp_path), 2) == seen
