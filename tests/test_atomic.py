"""Atomic writes and output-path checks (adrswarm.atomic)."""

import os

import pytest

from adrswarm.atomic import OutputPathError, atomic_path, check_writable, write_text


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("crash mid-write")
    assert target.read_text() == "old"
    assert sorted(os.listdir(tmp_path)) == ["out.txt"]


def test_a_complete_write_replaces_the_file(tmp_path):
    target = tmp_path / "out.txt"
    write_text(target, "new")
    assert target.read_text() == "new"
    assert sorted(os.listdir(tmp_path)) == ["out.txt"]


def test_written_files_get_the_usual_mode_not_the_temporary_one(tmp_path):
    write_text(tmp_path / "x", "")
    mask = os.umask(0)
    os.umask(mask)
    assert (tmp_path / "x").stat().st_mode & 0o777 == 0o666 & ~mask


def test_two_writers_get_distinct_temporaries(tmp_path):
    with atomic_path(tmp_path / "a") as one, atomic_path(tmp_path / "a") as two:
        assert one != two
        one.write_text("1")
        two.write_text("2")
    assert (tmp_path / "a").read_text() == "1"


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda p: p / "missing" / "x.nc", "does not exist"),
        (lambda p: (p / "file").write_text("") and None or p / "file" / "x.nc", "is not a directory"),
        (lambda p: p, "is a directory"),
    ],
)
def test_unwritable_paths_are_refused_before_work(tmp_path, make, message):
    with pytest.raises(OutputPathError, match=message):
        check_writable(make(tmp_path))
    assert not list(tmp_path.glob("**/*.probe"))


def test_an_existing_file_needs_overwrite(tmp_path):
    (tmp_path / "x.nc").write_text("")
    with pytest.raises(OutputPathError, match="overwrite=True"):  # the Python caller's way
        check_writable(tmp_path / "x.nc", overwrite=False)
    with pytest.raises(OutputPathError, match="--overwrite"):  # the command line's
        check_writable(tmp_path / "x.nc", overwrite=False, hint="--overwrite")
    assert check_writable(tmp_path / "x.nc", overwrite=True) == tmp_path / "x.nc"
