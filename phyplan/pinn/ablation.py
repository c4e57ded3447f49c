"""Learned skills with the learning taken out: what the formula of a skill's ansatz does alone.

A skill's ``ansatz(x, n)`` maps the network's raw output ``n`` to the outputs; with ``n = 0`` what is left is the
formula the network corrects (the ideal impact for ``hit``, the frictionless reflection for ``bounce``, the
first-order motion from the initial state for the time-dependent skills). Zeroing every weight gives exactly that.
"""

from __future__ import annotations

import copy

import torch

from phyplan.pinn.skill import NetworkSkill


def has_ansatz(cls: type[NetworkSkill]) -> bool:
    """Whether the skill states an analytic ansatz (outputs that are not the network's output alone)."""
    return cls.ansatz is not NetworkSkill.ansatz


def zeroed(skill: NetworkSkill) -> NetworkSkill:
    """A copy of ``skill`` with every network weight set to zero: the network's correction is off."""
    copied = copy.deepcopy(skill)
    with torch.no_grad():
        for p in copied.net.parameters():
            p.zero_()
    return copied
