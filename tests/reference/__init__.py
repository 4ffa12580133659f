"""The reference compiler (ltlf2dfa + MONA) behind a subprocess, for cross-checks.

``client.py`` (main venv) drives ``ltlf2dfa_worker.py`` (reference venv);
``ltlf.py`` is an independent parser/evaluator of our formula syntax used by
both. See tests/test_reference.py and benchmarks/compile_bench.py.
"""
