"""A learned rolling-ball skill for PhyPlan, and a task that chains it with the built-in skills."""
