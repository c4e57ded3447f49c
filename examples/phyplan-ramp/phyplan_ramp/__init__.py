"""An example PhyPlan plugin package."""
