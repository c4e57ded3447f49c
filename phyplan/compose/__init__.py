"""Skill composition: the world a chain of skills runs in and the pieces' state (:mod:`~phyplan.compose.world`), the
coarse simulator's predictions (:mod:`~phyplan.compose.chain`), and the checks of a task's chain
(:mod:`~phyplan.compose.check`)."""
