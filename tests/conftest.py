"""Hypothesis profiles for the suite, and a SIGINT the Ctrl-C tests can send.

``deterministic`` (the default): every run draws the same examples, so a CI run on a
clean clone passes or fails on the code alone. ``explore`` draws new ones each run, to
hunt for counterexamples: ``.venv/bin/python -m pytest --hypothesis-profile=explore``;
add a counterexample it finds to its test as an ``@example``.

A shell starts a background job (``nohup pytest &``) with SIGINT ignored, which its
children inherit, and a process that ignores SIGINT never sees the Ctrl-C the tests send
it: the suite takes Python's handler back, so the processes it starts get the default.
"""

import signal

from hypothesis import settings

settings.register_profile("deterministic", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile("deterministic")

if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)
