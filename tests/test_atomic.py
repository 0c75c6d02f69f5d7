"""atomic_path: temporary names that match no data pattern, the target intact on failure, a killed writer."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from humangen.atomic import atomic_path, write_text

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", ["walk.bvh", "rows.csv.gz", "cache.npz"])
def test_temp_name_is_hidden_and_ends_in_tmp(tmp_path, name):
    with atomic_path(tmp_path / name) as tmp:
        assert tmp.parent == tmp_path
        assert tmp.name.startswith(f".{name}.") and tmp.name.endswith(".tmp")
        assert not tmp.match("*.bvh") and not tmp.match("*.npz") and not tmp.match("*.gz")
        tmp.write_text("new")
    assert (tmp_path / name).read_text() == "new"
    assert [p.name for p in tmp_path.iterdir()] == [name]


def test_target_intact_after_exception(tmp_path):
    target = tmp_path / "keep.bvh"
    target.write_text("precious")
    with pytest.raises(RuntimeError, match="midway"):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("midway")
    assert target.read_text() == "precious"
    assert [p.name for p in tmp_path.iterdir()] == ["keep.bvh"]


def test_mode_follows_umask(tmp_path):
    write_text(tmp_path / "a.txt", "x")
    umask = os.umask(0)
    os.umask(umask)
    assert (tmp_path / "a.txt").stat().st_mode & 0o777 == 0o666 & ~umask


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL")
def test_killed_writer_leaves_nothing_a_dataset_glob_would_load(tmp_path):
    # The writer dies inside the block: no clean-up runs, so the temporary file stays behind.
    code = ("import os, sys; from pathlib import Path; sys.path.insert(0, sys.argv[2]); "
            "from humangen.atomic import atomic_path\n"
            "with atomic_path(Path(sys.argv[1]) / 'sub' / '01_01.bvh') as tmp:\n"
            "    tmp.write_text('HIERARCHY\\nROOT half-written')\n"
            "    os.kill(os.getpid(), 9)\n")
    proc = subprocess.run([sys.executable, "-c", code, str(tmp_path), str(ROOT)], capture_output=True)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    left = [p for p in tmp_path.rglob("*") if p.is_file()]
    assert len(left) == 1 and left[0].name.startswith(".01_01.bvh.") and left[0].suffix == ".tmp"
    assert list(tmp_path.glob("**/*.bvh")) == [] and list(tmp_path.rglob("*.bvh")) == []


def test_fsyncs_file_before_rename_and_folder_after(tmp_path, monkeypatch):
    import humangen.atomic as atomic

    calls = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd):
        calls.append(("fsync", "dir" if os.path.isdir(f"/proc/self/fd/{fd}") else "file"))
        real_fsync(fd)

    def replace(a, b):
        calls.append(("replace", Path(b).name))
        real_replace(a, b)

    monkeypatch.setattr(atomic.os, "fsync", fsync)
    monkeypatch.setattr(atomic.os, "replace", replace)
    write_text(tmp_path / "x.md", "text")
    if not Path("/proc/self/fd").exists():
        pytest.skip("needs /proc to tell a folder's descriptor from a file's")
    assert calls == [("fsync", "file"), ("replace", "x.md"), ("fsync", "dir")]
