"""Hypothesis profiles for the suite.

``deterministic`` (the default): every run draws the same examples, so a CI run on a
clean clone passes or fails on the code alone. ``explore`` draws new ones each run, to
hunt for counterexamples: ``.venv/bin/python -m pytest --hypothesis-profile=explore``;
add a counterexample it finds to its test as an ``@example``.
"""

from hypothesis import settings

settings.register_profile("deterministic", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile("deterministic")
