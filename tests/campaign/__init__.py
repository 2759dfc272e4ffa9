"""The long campaigns of issue 11, outside the default suite: ``python -m tests.campaign NAME``.

Each campaign (a module here with ``add_arguments(parser)`` and ``run(args) -> Results``)
prints a results table and exits non-zero if any row failed; ``tests/test_campaigns.py``
runs a short version of each in the default suite. See README.md, "Campaigns".
"""
