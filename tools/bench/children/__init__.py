"""The benchmark's child programs: each runs in a fresh interpreter, started by the harness
(``python -m bench.children.NAME STAGE [ARGS]``, cwd = the work folder, ``PYTHONPATH`` = the hairusd
snapshot and tools/), so that every measurement starts from a clean process and imports the installed
hairusd, never the source tree.

A measured program imports what it needs at module level (imports are not timed), takes its RSS after
the imports, times only its work and ends with ``measure.emit``: one JSON line with ``wall_s``,
``peak_rss_mb``, ``vm_hwm_mb``, ``import_rss_mb`` and its own fields. The others (stage writers, the
version probe) print what their caller reads.
"""
