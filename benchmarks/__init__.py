"""The benchmarks: speed and learning measurements, each a module run from the repository root.

    python -m benchmarks.env_speed --help          # any of them: what it measures, how to run it
    python -m benchmarks.make_results              # benchmarks/RESULTS.md from the reports

Each writes its report into ``benchmarks/results/`` with :mod:`benchmarks.report` (the command that
produced it, the date, the machine and the versions first). Not part of the installed package.
"""
