"""The Concord MAVLink dialect: common.xml plus the consensus messages (ids 44000–44099).

``concord.xml`` is the definition; ``concord.py`` is generated from it by
``python -m mission.dialect.generate`` and committed.
"""
