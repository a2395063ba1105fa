"""evorew.io: atomic writes leave shareable files, and one header check for every file format."""

import os
import stat

import pytest

from evorew.io import atomic_write, atomic_write_bytes, atomic_write_path, check_header


@pytest.fixture
def umask():
    """Set the process umask for a test and restore it afterwards."""
    old = os.umask(0o022)
    yield lambda mask: os.umask(mask)
    os.umask(old)


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.mark.parametrize("mask, want", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_atomic_writes_get_the_mode_of_an_ordinary_file(tmp_path, umask, mask, want):
    umask(mask)
    a = atomic_write_bytes(tmp_path / "a.json", b"{}")
    b = atomic_write(tmp_path / "sub" / "b.bin", lambda f: f.write(b"x"), fsync=True)
    c = atomic_write_path(tmp_path / "c.txt", lambda p: p.write_text("c"))
    plain = tmp_path / "plain"
    plain.write_text("")  # what open() gives under the same umask
    assert _mode(plain) == want
    assert [_mode(p) for p in (a, b, c)] == [want] * 3
    assert a.read_bytes() == b"{}" and b.read_bytes() == b"x" and c.read_text() == "c"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "c.txt", "plain", "sub"]


def test_a_failed_write_leaves_the_old_file_and_no_temp_file(tmp_path):
    path = atomic_write_bytes(tmp_path / "a", b"old")

    def boom(f):
        f.write(b"half")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        atomic_write(path, boom)
    assert path.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["a"]


class _Bad(ValueError):
    pass


def test_check_header_names_the_file_its_kind_and_the_remedy():
    ok = {"kind": "evorew.Thing", "version": 2, "x": 1}
    assert check_header(ok, "evorew.Thing", 2, "f.npz", _Bad, "redo it") is ok
    with pytest.raises(_Bad, match=r"f\.npz holds 'other', not an evorew\.Thing"):
        check_header({"kind": "other"}, "evorew.Thing", 2, "f.npz", _Bad, "redo it")
    with pytest.raises(_Bad, match=r"holds None, not an evorew\.Thing"):
        check_header([1, 2], "evorew.Thing", 2, "f.npz", _Bad, "redo it")
    with pytest.raises(_Bad, match=r"version 1; this evorew reads version 2: redo it"):
        check_header({**ok, "version": 1}, "evorew.Thing", 2, "f", _Bad, "redo it")
    card = {"format": "evorew.skill", "version": 1}
    assert check_header(card, "evorew.skill", 1, "card", _Bad, "", kind_key="format") is card
