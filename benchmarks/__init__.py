"""celhair benchmarks: one module per area (``bench_<area>.py``), each with a
``run() -> dict`` that measures ratios against a baseline timed in the same run.
``make bench`` (``python -m benchmarks [NAME...]``) writes benchmarks/results/<name>.json."""
