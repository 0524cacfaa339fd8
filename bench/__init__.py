"""The benchmarks: each module is run from the repository root as
`.venv/bin/python -m bench.NAME` and writes its JSON to bench/results/
(`bench.results_file`); `bench.losses` and `bench.procstat` are their shared helpers."""
