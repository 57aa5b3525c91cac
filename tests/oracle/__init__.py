"""Test oracle: the pure-Python time step the C engine was ported from (plain Python, slow).

Only tests import it (``tests/test_engine_equivalence.py``); the package ships one
implementation of the step, the engine's.
"""
