"""SIGINT and SIGTERM as the console script takes them: one line, exit 130 or 143, at any moment
of start-up, and never between the renames of a commit, whichever thread the signal lands on."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
from pxr import Sdf

from test_bake_command import _fur_stage, _snapshot

from helpers import hairusd_script


def _blocked(pid: int) -> bool:
    """The process has blocked SIGINT and SIGTERM (the console script's first statement)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            mask = int(next(ln for ln in f if ln.startswith("SigBlk:")).split()[1], 16)
    except (OSError, StopIteration):
        return False
    return all(mask & (1 << (s - 1)) for s in (signal.SIGINT, signal.SIGTERM))


@pytest.mark.parametrize("delay", [0.0, 0.02, 0.08, 0.2])
def test_sigint_during_start_up_exits_130_with_one_line(tmp_path, delay):
    # start-up is half a second of imports (usd-core, the schema plugin): a Ctrl-C there was swallowed
    # (the bake ran on, exit 0, after usd-core's tracebacks) or a traceback of the import. The signal
    # is sent `delay` after the console script's first statement (before it, the interpreter's own
    # start-up and the generated script's `import re`, a few ms, are Python's)
    if not os.path.exists("/proc/self/status"):
        pytest.skip("needs /proc to see the process's signal mask")
    root = _fur_stage(tmp_path / "fur.usda")
    before = _snapshot(tmp_path)
    proc = subprocess.Popen(hairusd_script() + ["bake", str(root), "--resolution", "16", "--directions", "16"],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 30
    while not _blocked(proc.pid) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.0005)
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == ["hairusd: interrupted"], err
    assert _snapshot(tmp_path) == before


def _run_with(tmp_path, root, patch: str, args=()):
    """The console script's start (signals blocked, then hairusd.cli.run) with `patch` applied first."""
    code = ("import os, signal, sys, threading, time\n"
            "signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})  # as hairusd_launch\n"
            + patch +
            f"sys.argv = ['hairusd', 'bake', {str(root)!r}, '--resolution', '16', '--directions', '16', *{list(args)!r}]\n"
            "from hairusd.cli import run\n"
            "run()\n")
    return subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120)


# a worker thread alive through the commit, as usd-core's TBB workers and thread pools are, started
# before it; then SIGTERM to the process between the bake layer's rename and the root layer's
_TERM_IN_COMMIT = """
from hairusd.io import atomic
from hairusd.stage import writer
add = writer.BakeWriter.add
def add_with_a_worker(self, *a, **k):
    threading.Thread(target=time.sleep, args=(60,), daemon=True).start()
    return add(self, *a, **k)
writer.BakeWriter.add = add_with_a_worker
keep_mode = atomic._keep_mode
def keep_mode_then_terminate(tmp, target):
    if target.endswith('fur.usda'):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.5)
    keep_mode(tmp, target)
atomic._keep_mode = keep_mode_then_terminate
"""


def test_sigterm_during_the_commit_waits_for_it(tmp_path):
    root = _fur_stage(tmp_path / "fur.usda")
    r = _run_with(tmp_path, root, _TERM_IN_COMMIT)
    assert r.returncode == 143, r.stderr
    assert r.stderr.strip().splitlines()[-1] == "hairusd: terminated; the files it was writing were completed first"
    layer = Sdf.Layer.OpenAsAnonymous(str(root))
    assert [os.path.basename(p) for p in layer.subLayerPaths] == ["fur.selfshadow.usdc"]
    assert Sdf.Layer.OpenAsAnonymous(str(tmp_path / "fur.selfshadow.usdc")).GetPrimAtPath("/fur")
    assert sorted(os.listdir(tmp_path)) == ["fur.selfshadow.usdc", "fur.usda"]


_TERM_IN_THE_KERNEL = """
from hairusd.bake import selfshadow
bake_scene = selfshadow.bake_scene
def bake_then_wait(*a, **k):
    result = bake_scene(*a, **k)
    print('baked', flush=True)
    time.sleep(60)  # a long core call
    return result
import hairusd.commands.bake as command
command.bake_scene = bake_then_wait
"""


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_outside_the_commit_stops_at_once_and_leaves_the_stage(tmp_path, sig):
    root = _fur_stage(tmp_path / "fur.usda")
    before = _snapshot(tmp_path)
    code = ("import os, signal, sys, threading, time\n"
            "signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})\n" + _TERM_IN_THE_KERNEL +
            f"sys.argv = ['hairusd', 'bake', {str(root)!r}, '--resolution', '16', '--directions', '16']\n"
            "from hairusd.cli import run\nrun()\n")
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "baked"
    t0 = time.perf_counter()
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=30)
    assert time.perf_counter() - t0 < 10  # not after the 60 s call
    assert proc.returncode == 128 + sig, err
    word = "interrupted" if sig == signal.SIGINT else "terminated"
    assert err.strip().splitlines()[-1] == f"hairusd: {word}"
    assert _snapshot(tmp_path) == before
