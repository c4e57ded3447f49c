"""Physics-informed skill networks: the network skill base class, datasets and the trainer.

Following DeepXDE's split, a skill states its problem (inputs, ranges, hard-constrained ansatz, residual) and
its data generator; :mod:`phyplan.pinn.train` fits any of them the same way.
"""

from phyplan.core.skill import ranges
from phyplan.pinn.dataset import Dataset
from phyplan.pinn.skill import VARIANTS, NetworkSkill, OutOfRangeWarning
from phyplan.pinn.train import SHIPPED_VARIANTS, fit, relative_l2, train_skill, validation_data

__all__ = [
    "SHIPPED_VARIANTS",
    "VARIANTS",
    "Dataset",
    "NetworkSkill",
    "OutOfRangeWarning",
    "fit",
    "ranges",
    "relative_l2",
    "train_skill",
    "validation_data",
]
