"""`hairusd bake` on a stage a user cares about: it says what it changed, keeps read-only files so
(and a rewritten file's mode), takes turns with a second bake of the same stage, and cleans up the
temporaries of bakes that were killed."""
from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import threading
import time

import pytest
from pxr import Sdf, Usd

from hairusd.io import atomic
from hairusd.stage.writer import BakeWriter, stage_lock

from test_bake_command import _fur_stage, _hairusd, _snapshot

QUICK = ["--resolution", "16", "--directions", "16"]


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def test_bake_says_which_layer_it_edited(tmp_path):
    root = _fur_stage(tmp_path / "fur.usda")
    r = _hairusd("bake", root, *QUICK, "--json-stats", "s.json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert f"into {tmp_path / 'fur.selfshadow.usdc'}, and added it as a subLayer of {root} in" in r.stderr
    assert json.loads((tmp_path / "s.json").read_text())["edited_layer"] == str(root)
    r = _hairusd("bake", root, *QUICK, "--json-stats", "s.json", cwd=tmp_path)  # the root names it already
    assert r.returncode == 0, r.stderr
    assert f"(already a subLayer of {root}, which is unchanged)" in r.stderr
    assert json.loads((tmp_path / "s.json").read_text())["edited_layer"] is None


@pytest.mark.parametrize("mode", [[], ["--in-place"]], ids=["sibling", "in-place"])
def test_a_read_only_root_layer_is_refused_unless_allowed(tmp_path, mode):
    # as root, os.access says every file is writable: the mode bits decide
    root = _fur_stage(tmp_path / "fur.usda")
    os.chmod(root, 0o444)
    before = _snapshot(tmp_path)
    r = _hairusd("bake", root, *mode, *QUICK, cwd=tmp_path)
    assert r.returncode == 2
    line, = r.stderr.strip().splitlines()
    assert str(root) in line and "read-only (mode 444)" in line and "--allow-read-only" in line
    assert _snapshot(tmp_path) == before and _mode(root) == 0o444
    r = _hairusd("bake", root, *mode, *QUICK, "--allow-read-only", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert _mode(root) == 0o444  # written, and still read-only
    assert _snapshot(tmp_path) != before


def test_a_rewritten_layer_keeps_its_mode(tmp_path):
    root = _fur_stage(tmp_path / "fur.usda")
    os.chmod(root, 0o640)
    r = _hairusd("bake", root, *QUICK, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "fur.selfshadow.usdc" in root.read_text() and _mode(root) == 0o640
    layer = tmp_path / "fur.selfshadow.usdc"
    os.chmod(layer, 0o600)
    r = _hairusd("bake", root, *QUICK, cwd=tmp_path)  # re-bake: the bake layer is replaced
    assert r.returncode == 0, r.stderr
    assert _mode(layer) == 0o600 and _mode(root) == 0o640


@pytest.mark.parametrize("suffix", [".usda", ".usdc"])
def test_a_bake_committed_after_another_sees_its_sublayer(tmp_path, suffix):
    # this process reads the stage and bakes; another bake of the stage commits meanwhile; this one
    # then commits over a root that already names the layer (a crate root failed with "Duplicate item")
    from hairusd.bake.selfshadow import bake_scene
    from hairusd.scene.pipeline import build_scene

    root_path = _fur_stage(tmp_path / f"fur{suffix}")
    stage = Usd.Stage.Open(str(root_path))
    writer = BakeWriter(stage.GetRootLayer())
    result = bake_scene(build_scene(stage), 16, 16)
    writer.add(result.prims, result.scale, result.stats)
    r = _hairusd("bake", root_path, *QUICK, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert writer.commit() == str(tmp_path / "fur.selfshadow.usdc")
    assert writer.edited is None
    fresh = Sdf.Layer.OpenAsAnonymous(str(root_path))
    assert [os.path.basename(p) for p in fresh.subLayerPaths].count("fur.selfshadow.usdc") == 1
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".")]


def test_two_bakes_at_once_both_succeed(tmp_path):
    root = _fur_stage(tmp_path / "fur.usdc", hairs=3000)
    procs = [subprocess.Popen(["hairusd", "bake", str(root), *QUICK], cwd=tmp_path, stderr=subprocess.PIPE,
                              text=True) for _ in range(2)]
    for p in procs:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
    fresh = Sdf.Layer.OpenAsAnonymous(str(root))
    assert [os.path.basename(p) for p in fresh.subLayerPaths] == ["fur.selfshadow.usdc"]
    assert Usd.Stage.Open(str(root)).GetPrimAtPath("/fur").GetAttribute("primvars:selfShadow:depth").Get()
    assert sorted(os.listdir(tmp_path)) == ["fur.selfshadow.usdc", "fur.usdc"]


def test_the_stage_lock_is_exclusive_and_follows_a_replaced_root(tmp_path):
    root = tmp_path / "root.usda"
    root.write_text("#usda 1.0\n")
    order = []

    def second():
        with stage_lock(str(root)):
            order.append(("second", root.read_text()))

    with stage_lock(str(root)):
        t = threading.Thread(target=second)
        t.start()
        time.sleep(0.3)
        assert not order  # waiting on the first holder
        new = tmp_path / "new.usda"
        new.write_text("#usda 1.0\n# replaced\n")
        os.replace(new, root)  # what a commit does to the root layer
        order.append(("first", None))
    t.join(timeout=10)
    assert order == [("first", None), ("second", "#usda 1.0\n# replaced\n")]


def _dead_pid() -> int:
    p = subprocess.Popen(["true"])
    p.wait()
    return p.pid


def test_a_later_bake_removes_temporaries_of_killed_processes_only(tmp_path):
    root = _fur_stage(tmp_path / "fur.usda")
    tag = atomic._TAG
    stale = [f".hairusd-{_dead_pid()}@{tag}-abcd1234.usdc", f".hairusd-{_dead_pid()}@{tag}-efgh5678.usda"]
    kept = [f".hairusd-{os.getpid()}@{tag}-live0000.usdc",  # its owner (this test) is running
            f".hairusd-{_dead_pid()}@0badf00d-other000.usdc",  # another machine's: its pid means nothing here
            ".hairusd-abcd1234.usdc", "notes.txt"]  # not hairusd's owner-named temporaries
    for name in stale + kept:
        (tmp_path / name).write_bytes(b"x")
    r = _hairusd("bake", root, *QUICK, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    names = set(os.listdir(tmp_path))
    assert not names & set(stale)
    assert set(kept) <= names


def test_a_killed_bake_leaves_temporaries_the_next_bake_removes(tmp_path):
    import signal

    root = _fur_stage(tmp_path / "fur.usda", hairs=3000)
    # killed inside the commit, its temporaries written: the bake layer's export is slowed to be sure
    code = ("import os, signal, sys, time\n"
            "signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})\n"
            "from hairusd.stage import writer\n"
            "export = writer._export\n"
            "def slow(layer, tmp, target):\n"
            "    export(layer, tmp, target)\n"
            "    print('exported', flush=True); time.sleep(60)\n"
            "writer._export = slow\n"
            f"sys.argv = ['hairusd', 'bake', {str(root)!r}, '--resolution', '16', '--directions', '16']\n"
            "from hairusd.cli import run\n"
            "run()\n")
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=tmp_path, stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "exported"
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    left = [n for n in os.listdir(tmp_path) if n.startswith(".hairusd-")]
    assert left  # SIGKILL: nothing could remove it
    r = _hairusd("bake", root, *QUICK, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert sorted(os.listdir(tmp_path)) == ["fur.selfshadow.usdc", "fur.usda"]
