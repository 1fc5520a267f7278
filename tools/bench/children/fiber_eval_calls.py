"""The fiber-eval benchmark's child: times FiberModel.evaluate / albedo / scatter_fractions and the batch
shading (fiber_shade_vertices) on N random vertices, in one thread (the parent sets HAIRUSD_THREADS=1),
and prints ns per evaluation (the fastest of the repeats, the least disturbed by other processes; process
CPU time; null for a call this build lacks) as one JSON line. Between the shading cases' 1 and 3 lights lie two lights' evaluations.

    python -m bench.children.fiber_eval_calls N REPEAT SEED
"""
import json
import sys
import time

import numpy as np

from hairusd import _core


def _unit(rng, n):
    v = rng.normal(size=(n, 3)).astype(np.float32)
    return (v / np.linalg.norm(v, axis=1, keepdims=True)).astype(np.float32)


def _timed(call, n, repeat):
    try:
        call()  # warm: page in the tables and the outputs
    except TypeError:  # a call that this build of hairusd lacks (an older one, for a comparison)
        return None
    ns = []
    for _ in range(repeat):
        t0 = time.process_time()
        call()
        ns.append((time.process_time() - t0) * 1e9 / n)
    return min(ns)


def cases(n, seed):
    """name: (call, evaluations per call)"""
    rng = np.random.default_rng(seed)
    t, l, e = _unit(rng, n), _unit(rng, n), _unit(rng, n)
    sigma = _core.fiber_sigma_a_from_color((0.55, 0.38, 0.22), 0.3) * np.ones((n, 3), np.float32)
    sigma = (sigma * rng.uniform(0.5, 1.5, size=(n, 3))).astype(np.float32)
    model = _core.FiberModel()  # the defaults: melanin brown
    lobe = _core.FiberLobeControls((0.9, 0.8, 0.7), 1.2, 0.0, 1.0)
    controlled = model.with_controls(_core.FiberControls(R=lobe))
    face = np.array([0.3, 0.8, -0.52], np.float32)
    face /= np.linalg.norm(face)
    pos = (rng.normal(size=(n, 3)) * 0.2 + np.array([0.0, 0.0, -5.0])).astype(np.float32)
    color = rng.uniform(0.1, 0.9, size=(n, 3)).astype(np.float32)
    lights = [_core.Light(kind=0, direction=d, position=(0.0, 0.0, 0.0), radiance=(1.0, 1.0, 1.0), area=1.0)
              for d in ((0.3, 0.8, 0.52), (-0.7, 0.2, 0.7), (0.0, -0.6, -0.8))]
    def shade(k):  # in the renderer's batches of 2048 vertices (tessellate/shade_step.hpp), which stay in cache
        def call():
            for b in range(0, n, 2048):
                _core.fiber_shade_vertices(model, pos[b:b + 2048], t[b:b + 2048], color[b:b + 2048], lights[:k],
                                           from_color=True)
        return call

    return {
        "evaluate own sigma": (lambda: model.evaluate(t, l, e), n),
        "evaluate per-vertex sigma": (lambda: model.evaluate(t, l, e, sigma_a=sigma), n),
        "evaluate one light (dome face)": (lambda: model.evaluate(t, face, e, sigma_a=sigma), n),
        "evaluate controlled": (lambda: controlled.evaluate(t, l, e, sigma_a=sigma), n),
        "albedo own sigma": (lambda: model.albedo(t, e), n),
        "albedo per-vertex sigma": (lambda: model.albedo(t, e, sigma_a=sigma), n),
        "scatter_fractions own sigma": (lambda: model.scatter_fractions(t, l), n),
        "scatter_fractions per-vertex sigma": (lambda: model.scatter_fractions(t, l, sigma_a=sigma), n),
        "evaluate per-vertex sigma via eye terms": (
            lambda: model.evaluate(t, l, e, sigma_a=sigma, via_eye_terms=True), n),
        "shade 1 light, colour (per vertex)": (shade(1), n),
        "shade 3 lights, colour (per vertex)": (shade(3), n),
    }


if __name__ == "__main__":
    n, repeat, seed = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
    rows = {name: _timed(call, count, repeat) for name, (call, count) in cases(n, seed).items()}
    print(json.dumps({"n": n, "repeat": repeat, "ns_per_eval": rows}))
