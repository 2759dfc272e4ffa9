"""A run as the tools robotics people use read it: ``run.mcap`` (:mod:`gcs.record.writer`),
what a coordinator's run puts in it (:mod:`gcs.record.follow`), its messages and schemas
(:mod:`gcs.record.messages`) and its reader (:mod:`gcs.record.reader`)."""
