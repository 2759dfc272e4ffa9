"""The ``concord`` command: the top floor that wires mission, sitl and gcs together."""
