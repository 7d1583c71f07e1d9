"""mbc_daq.bag.metadata.is_bag_file / is_bag_dir: the one "is this a bag?" predicate."""

from __future__ import annotations

from pathlib import Path

import pytest

from mbc_daq.bag import BagExistsError, Rosbag2McapWriter, is_bag_dir, is_bag_file


@pytest.mark.parametrize("name, expected", [
    ("metadata.yaml", True), ("trial_0.mcap", True), (".metadata.yaml.1234.tmp", True),
    ("notes.txt", False), ("metadata.yml", False), (".metadata.yaml.1234", False),
])
def test_bag_file_names(tmp_path: Path, name: str, expected: bool) -> None:
    (tmp_path / name).write_bytes(b"x")
    assert is_bag_file(tmp_path / name) is expected


def test_a_directory_or_a_symlink_is_no_bag_file(tmp_path: Path) -> None:
    (tmp_path / "a.mcap").mkdir()
    (tmp_path / "real.txt").write_bytes(b"user data")
    (tmp_path / "b.mcap").symlink_to(tmp_path / "real.txt")
    assert not is_bag_file(tmp_path / "a.mcap")
    assert not is_bag_file(tmp_path / "b.mcap")


def test_bag_dir(tmp_path: Path) -> None:
    assert not is_bag_dir(tmp_path)
    (tmp_path / "trial_0.mcap").write_bytes(b"")
    assert is_bag_dir(tmp_path)
    assert not is_bag_dir(tmp_path / "trial_0.mcap")


def test_overwrite_leaves_a_symlinked_entry_alone(tmp_path: Path) -> None:
    # the writer's overwrite uses the predicate mbc_profiles.sweep.resume.remove_stale_bag
    # uses (it refused symlinks before; the writer's own copy accepted them)
    bag = tmp_path / "trial"
    bag.mkdir()
    (tmp_path / "user.txt").write_bytes(b"user data")
    (bag / "trial_0.mcap").symlink_to(tmp_path / "user.txt")
    with pytest.raises(BagExistsError, match="non-bag entries"):
        Rosbag2McapWriter(bag, overwrite=True)
    assert (bag / "trial_0.mcap").is_symlink()
