"""The options of the ``gru`` head, for validation: no torch here.

``in_dim`` and ``num_classes`` are not options: the core passes them, from the features and
the task's vocabulary.
"""

from pydantic import Field

from gesturebench.options import PluginOptions


class GRUOptions(PluginOptions):
    hidden: int = Field(64, ge=1, description="GRU units per direction")
    layers: int = Field(1, ge=1, description="stacked GRU layers")
    epochs: int = Field(20, ge=1, description="passes over the fold's training videos")
    lr: float = Field(1e-3, gt=0, description="Adam learning rate")
