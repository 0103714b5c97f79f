"""Dataset formats and builders for training the generator.

``records`` (format v2: the grasp, its label and how to rebuild it), ``rebuild`` (records -> maps),
``units`` / ``engine`` / ``folder`` (building, resumable and parallel), ``reader`` (what the
trainer reads), ``samples`` (the training sample and the v1 format). See ``data/README.md``.
"""

from .samples import LabelledSample, load_samples, save_samples

__all__ = ["LabelledSample", "load_samples", "save_samples"]
