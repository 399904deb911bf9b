"""Benchmarks: each ``benchmarks/bench_*.py`` module has a ``main()`` that prints a table.

Run all with ``python -m benchmarks``, or some with ``python -m benchmarks control_step``. Tests never time
anything; numbers live here and in the README.
"""
