"""Training the learned subgoal model (``vlmnav train``; PyTorch, the ``train`` extra).

The pipeline (:mod:`~vlmnav.training.pipeline`) drives training worlds
(:mod:`~vlmnav.training.floorplans`: HouseExpo plans; procedural buildings), records
every decision with the labels the truth gives it (:mod:`~vlmnav.training.labels`,
:mod:`~vlmnav.training.collect`) and fits the network (:mod:`~vlmnav.training.fit`).
These modules read the ground truth; nothing in :mod:`vlmnav.scoring` imports them.
"""
