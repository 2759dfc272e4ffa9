"""Vehicles: dynamics, flight and drive controllers, autopilot and MAVLink endpoint.

Stands on :mod:`mission`; talks to :mod:`gcs` only over MAVLink.
"""
