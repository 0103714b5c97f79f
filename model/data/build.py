"""Generator training data from the physics-only synthesizer, labelled as the paper labels a grasp.

The paper labels GRAB's captured grasps. This project has no captured human grasps it may ship, so
the grasps come from the physics-only synthesizer (``forcegrasp.model.optimize.synthesize``) on the
training objects of ``shared/objects.md`` (procedural shapes and the listed YCB training objects;
the 10 HO3D benchmark objects and the blind-test YCB objects are refused, ``catalog``). Each grasp is
labelled by ``forcegrasp.model.labelling.label_grasp`` (dynamic parameter search, least-acceleration
frame, point contacts) and kept as a v2 record (``records``); its maps are rebuilt on load
(``rebuild``). The pieces: ``units`` (one object under one rotation), ``engine`` (a resumable,
parallel build into a ``folder``), ``forcegrasp.service.dataset_queue`` (the same units on the
service queue), ``reader`` (what the trainer reads).

This module keeps the names the rest of the project imported from the first (v1) builder.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from forcegrasp.model.data.catalog import default_object_names

if TYPE_CHECKING:  # pragma: no cover
    from forcegrasp.model.objects import GraspObject


def training_object(name: str, seed: int = 0) -> GraspObject:
    """A training object in its file's orientation (gravity -z): ``"shape:<k>"`` of seed family
    ``seed``, or a YCB training name; a ``ValueError`` for any other object (objects.md)."""
    from forcegrasp.model.data.rebuild import load_training_object

    return load_training_object(name, seed, (0.0, 0.0, -1.0))


__all__ = ["default_object_names", "training_object"]
