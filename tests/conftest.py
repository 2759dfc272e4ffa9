"""Hypothesis profiles for the suite, and a SIGINT the Ctrl-C tests can send.

``deterministic`` (the default): every run draws the same examples, so a CI run on a
clean clone passes or fails on the code alone. ``explore`` draws new ones each run, to
hunt for counterexamples: ``.venv/bin/python -m pytest --hypothesis-profile=explore``;
add a counterexample it finds to its test as an ``@example``.

A shell starts a background job (``nohup pytest &``) with SIGINT (and nohup SIGHUP)
ignored, which its children inherit, and a process that ignores a signal never sees the
one the tests send it: the suite handles them itself instead (SIGINT as Python does,
SIGHUP by doing nothing, as nohup meant), so the processes it starts get the defaults.
"""

import signal

from hypothesis import settings

settings.register_profile("deterministic", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile("deterministic")

if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)
if signal.getsignal(signal.SIGHUP) is signal.SIG_IGN:
    signal.signal(signal.SIGHUP, lambda signum, frame: None)
