"""hairusd benchmarks: wall time and peak memory, each repetition in a fresh process.

    python tools/bench.py read   [--hairs N] [--points P] [--repeat R] [--work DIR] [--json FILE]
    python tools/bench.py render [--quick] [--repeat R] [--work DIR] [--json FILE]
    python tools/bench.py bake   [--quick] [--repeat R] [--work DIR] [--json FILE]
    python tools/bench.py preview [--hairs N] [--size W H]
    python tools/bench.py preview-light [--hairs N] [--size W H] [--frames F]
    python tools/bench.py filters [--stages S ...] [--hairs N] [--resolution W H]
    python tools/bench.py fiber-eval [--vertices N] [--repeat R]
    python tools/bench.py tolerance|cull-lod|selfshadow [--stages S ...] [--repeat R] [--work DIR]
    python tools/bench.py report [--quick] [--repeat R] [--work DIR] [--out docs/bench] [--sections A,B]

(``pip install '.[bench]'`` first: matplotlib for the plots, flip-evaluator for FLIP.)

The package (tools/bench/, run through the thin tools/bench.py or ``python -m bench`` from tools/):

  cli            the subcommands and their shared options
  harness        fresh processes: the children's environment, the quiet-machine wait, the other
                 processes' CPU, the snapshot of the installed hairusd every child imports
  stages         the generated stages, cached under --work (default bench_out/)
  children/      the child programs, one module each, run as ``python -m bench.children.NAME``
  ground_truth   the bake's ray-marched ground truth through the actual strands
  metrics        a bake against the ground truth; an image against a reference (MAE, FLIP)
  read, render, bake, preview, preview_light, filters, accuracy, modes, fiber_eval
                 the sections: what each measures, and its tables in the report
  plots, report  docs/bench/README.md, results.json and the plots

The render/bake stages are tools/make_sample_stages.py's furball benchmark stages (``--only furball
--hairs N``), generated once and cached under --work, as are the bake's ground-truth npz files (minutes
to build the first time). Each repetition runs in its own interpreter (cwd = --work, so the installed
hairusd is imported, never the source tree) and reports its own wall time for the measured work only
(imports excluded) and its peak RSS (``ru_maxrss``, which includes the interpreter and the imported
libraries: the ``import RSS`` column is that baseline). CLI runs report the command's own --json-stats
times beside the process wall (interpreter start and imports included). Other processes' CPU use is
recorded beside every run: on a small machine anything else running inflates the times.
"""
