"""fmu_common.files.atomic_write and AtomicFile: the file is whole or untouched, each write has its own temporary
file, and the result has an ordinary file's permissions."""
import os

import pytest

from fmu_common.files import AtomicFile, atomic_write, new_file_mode


def test_the_new_file_replaces_the_old_one_whole(tmp_path):
    path = tmp_path / "sub" / "out.txt"
    assert atomic_write(path, lambda tmp: tmp.write_text("first")) == path
    atomic_write(path, lambda tmp: tmp.write_text("second"))
    assert path.read_text() == "second"
    assert os.stat(path).st_mode & 0o777 == new_file_mode()
    assert sorted(p.name for p in path.parent.iterdir()) == ["out.txt"]


def test_a_failed_write_leaves_the_old_file_and_no_temporary_file(tmp_path):
    path = tmp_path / "out.txt"
    path.write_text("old")

    def fail(tmp):
        tmp.write_text("half")
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError, match="No space left"):
        atomic_write(path, fail)
    assert path.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]


def test_writes_of_one_path_never_share_a_temporary_file(tmp_path):
    path = tmp_path / "out.bin"
    names = []

    def inner(tmp):                      # a second write of the same path while the first is under way
        names.append(tmp.name)
        tmp.write_bytes(b"inner")

    def outer(tmp):
        names.append(tmp.name)
        tmp.write_bytes(b"outer")
        atomic_write(path, inner)
        assert tmp.read_bytes() == b"outer"      # the inner write did not touch this one's file

    atomic_write(path, outer)
    assert names[0] != names[1] and all(n.startswith(".out.bin.") for n in names)
    assert path.read_bytes() == b"outer"


def test_a_streamed_file_replaces_the_old_one_whole_when_its_block_ends(tmp_path):
    path = tmp_path / "sub" / "out.csv"
    with AtomicFile(path) as f:
        f.write(b"a,b\n")
        assert not path.exists()                                  # nothing there while it is being written
        (tmp,) = path.parent.iterdir()
        assert tmp.name.startswith(f".out.csv.{os.getpid()}.") and tmp.name.endswith(".tmp")
        f.write(b"1,2\n")
    assert path.read_bytes() == b"a,b\n1,2\n"
    assert os.stat(path).st_mode & 0o777 == new_file_mode()
    with AtomicFile(path, "w", encoding="utf-8") as f:           # text, any of open's options
        f.write("second\n")
    assert path.read_text() == "second\n"
    assert sorted(p.name for p in path.parent.iterdir()) == ["out.csv"]


def test_a_streamed_file_that_fails_leaves_the_old_file_and_no_temporary_file(tmp_path):
    path = tmp_path / "out.csv"
    path.write_text("old")
    with pytest.raises(OSError, match="No space left"):
        with AtomicFile(path) as f:
            f.write(b"half")
            raise OSError(28, "No space left on device")
    assert path.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]


def test_a_streamed_file_is_committed_to_another_name_or_discarded(tmp_path):
    path = tmp_path / "out.csv"
    kept = AtomicFile(path)
    kept.file.write(b"part")
    assert kept.commit(tmp_path / "out.incomplete.csv") == tmp_path / "out.incomplete.csv"
    dropped = AtomicFile(path)
    dropped.file.write(b"never")
    dropped.discard()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.incomplete.csv"]
    assert (tmp_path / "out.incomplete.csv").read_bytes() == b"part"
