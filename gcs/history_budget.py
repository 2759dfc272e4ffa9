"""How much history the ground station keeps of each vehicle for its trails and plots
(:class:`gcs.fleet_model.series.Series`, ``--history-len``): the numbers alone, so that the
command line can say them without importing the fleet model."""

HISTORY_LEN = 6000  #: default rows of history a vehicle keeps (10 min at 10 Hz)
#: rows of history a whole fleet keeps at most (67 MB): beyond 100 vehicles each keeps its share
FLEET_HISTORY_ROWS = 600_000
MIN_HISTORY_LEN = 600  #: ...but never less than a minute at 10 Hz
