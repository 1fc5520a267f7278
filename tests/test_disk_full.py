"""A full disk: bake, convert and render exit 1 with one line naming the file, and leave nothing
partial (no truncated file under the target's name, no temporaries, the stage as it was).

Two ways to run out of room: a small tmpfs (where the tests may mount one, as root), whose free
space is filled to what each case leaves; and everywhere, a file-size limit (RLIMIT_FSIZE: a write
past it fails with EFBIG, as a write past a full disk fails with ENOSPC).
"""
from __future__ import annotations

import os
import resource
import shutil
import subprocess

import pytest

from test_bake_command import _fur_stage

from helpers import REPO, hairusd_script

FILL = "zz-fill"


def _file_size_limit(size: int):
    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))
    return limit


class Room:
    """A folder where hairusd runs with only `room` bytes to write."""

    def __init__(self, folder, kind):
        self.folder, self.kind = folder, kind

    def run(self, args, room: int):
        env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
        preexec = None
        if self.kind == "tmpfs":
            st = os.statvfs(self.folder)
            fill = max(0, st.f_bavail * st.f_frsize - room)
            with open(self.folder / FILL, "wb") as f:
                f.truncate(0)
                f.write(b"\0" * fill)  # tmpfs pages are allocated as written
        else:
            preexec = _file_size_limit(room)
        try:
            return subprocess.run(hairusd_script() + [str(a) for a in args], cwd=self.folder, capture_output=True,
                                  text=True, timeout=300, env=env, preexec_fn=preexec)
        finally:
            if self.kind == "tmpfs":
                os.unlink(self.folder / FILL)

    def files(self):
        return {p.name: p.read_bytes() for p in self.folder.iterdir() if p.name != FILL}


@pytest.fixture(params=["file-size-limit", "tmpfs"])
def room(request, tmp_path):
    if request.param == "file-size-limit":
        folder = tmp_path / "limited"
        folder.mkdir()
        yield Room(folder, "fsize")
        return
    if os.geteuid() != 0 or not shutil.which("mount"):
        pytest.skip("mounting a tmpfs needs root")
    folder = tmp_path / "tmpfs"
    folder.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(folder)],
                      capture_output=True).returncode != 0:
        pytest.skip("cannot mount a tmpfs here")
    try:
        yield Room(folder, "tmpfs")
    finally:
        subprocess.run(["umount", str(folder)], capture_output=True)


def _assert_one_line_about(r, names):
    assert r.returncode == 1, (r.returncode, r.stderr)
    lines = [ln for ln in r.stderr.strip().splitlines() if not ln.startswith("hairusd: warning:")
             and not ln.startswith("hairusd: note:")]
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("hairusd: error: ") and "cannot write" in lines[0]
    assert any(n in lines[0] for n in names), lines[0]


def test_bake_on_a_full_disk(room):
    root = _fur_stage(room.folder / "fur.usda", hairs=2000)
    before = room.files()
    layer_bytes = 12000 * 16  # normals and depths, about
    # no room; room for part of the bake layer; room for the layer but not the root layer's new copy
    for free in (0, layer_bytes // 2, layer_bytes + 60_000):
        r = room.run(["bake", root, "--resolution", "16", "--directions", "16"], free)
        _assert_one_line_about(r, ["fur.selfshadow.usdc", "fur.usda"])
        assert room.files() == before, free  # no bake layer, no temporary, the root as it was


def test_convert_on_a_full_disk(room):
    src = _fur_stage(room.folder / "fur.usda", hairs=2000)
    before = room.files()
    for free in (0, 100_000):
        r = room.run(["convert", src, "out.usdc"], free)
        _assert_one_line_about(r, ["out.usdc"])
        assert room.files() == before


def test_render_on_a_full_disk_leaves_neither_image(room):
    for f in ("hairball.usda", "hairball_geo.usdc"):
        shutil.copy(REPO / "sample_stages" / f, room.folder / f)
    args = ["render", "hairball.usda", "-o", "out.exr", "--resolution", "320", "240"]
    r = room.run(args, 1 << 30)
    assert r.returncode == 0, r.stderr
    exr, png = (room.folder / "out.exr").stat().st_size, (room.folder / "out.png").stat().st_size
    (room.folder / "out.exr").unlink()
    (room.folder / "out.png").unlink()
    before = room.files()
    # room for the PNG (which used to be renamed into place on its own) but not the EXR, and for neither
    for free in sorted({min(exr, png) + 4096, 0}):
        r = room.run(args, free)
        _assert_one_line_about(r, ["out.exr", "out.png"])
        assert room.files() == before, free
