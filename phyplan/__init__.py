"""PhyPlan: physical task planning with physics-informed skill networks."""

__version__ = "0.1.0"
