# A one-minute sweep: every task, three planners, two contexts, three trials.
name: smoke
description: A quick check that the sweep, the executors and the report work end to end.
tasks: [launch, slide, bounce, bridge]
planners:
  - random
  - phyplan-noadapt
  - {id: phyplan, options: {iterations: 5, samples: 10}}
contexts: 2
trials: 3
seeds: [0]
