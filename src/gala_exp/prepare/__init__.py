"""Table VIII's releases -> what the DataModule reads (LeRobot v3.0 + the hand sidecar), on a data engine:
`pipeline.prepare` (discover, convert on Ray Data or in-process, assemble, manifest); one converter per release
(`hoi4d`); the unit/work-folder contract that makes it resumable (`units`)."""
