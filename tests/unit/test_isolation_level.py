"""The sandbox's isolation level: full only with every part, else the parts that hold."""

from __future__ import annotations

import os

import pytest

from fddbench.detect.sandbox import namespaces
from fddbench.detect.sandbox.confine import FULL, isolation_level


def test_full_needs_landlock_abi_6_and_own_namespaces() -> None:
    assert isolation_level(7, True) == FULL
    assert isolation_level(6, True) == FULL
    assert isolation_level(6, False) != FULL and "not root" in isolation_level(6, False)
    assert isolation_level(5, True).startswith("partial: Landlock ABI 5")
    assert "signals (Linux 6.12)" in isolation_level(5, True)
    assert "network (Linux 6.7)" in isolation_level(3, True)
    assert isolation_level(0, True).startswith("partial: no Landlock; own PID")
    assert isolation_level(0, False) == "partial: no Landlock; the campaign's uid and namespaces (not root)"


def test_namespaces_are_offered_to_root_only() -> None:
    if os.geteuid() != 0:
        assert not namespaces.available()
    else:
        assert isinstance(namespaces.available(), bool)


def test_children_have_distinct_uids_outside_the_users_file() -> None:
    import pwd

    uids = {namespaces.child_uid(pid) for pid in (2, 300, 4_194_304)}
    assert len(uids) == 3 and min(uids) > 2_000_000_000 and max(uids) < 2**32 - 1
    for uid in uids:
        with pytest.raises(KeyError):
            pwd.getpwuid(uid)


def test_closed_directories_are_found_outermost_first(tmp_path) -> None:
    outer = tmp_path / "a"
    inner = outer / "b" / "c"
    inner.mkdir(parents=True)
    (inner / "plugin.py").write_text("x = 1\n")
    outer.chmod(0o700)
    inner.chmod(0o700)
    found = namespaces._closed_dirs([str(inner / "plugin.py")])
    assert found.index(str(outer)) < found.index(str(inner))
    assert str(outer / "b") not in found
