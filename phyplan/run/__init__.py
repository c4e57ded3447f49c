"""Running trials: the runner that asks a planner, simulates, scores, records and logs each trial; the results store,
the Rerun recording, provenance, and the statistics and estimates read from the records."""
