"""The operator's side: links, fleet model, consensus coordinator, Textual app.

Stands on :mod:`mission`; talks to :mod:`sitl` only over MAVLink.
"""
