"""Stage 5, PIOM (the paper's Physics-aware Interaction Optimization Model): the model
(:mod:`~gen2real.piom.modeling`, configured by :mod:`~gen2real.piom.configuration`), its losses,
training data, training, refinement backends, metrics and the stage's library call.

Importing this package imports no torch: the config schema reads :mod:`~gen2real.piom.configuration`.
"""

#: bump when the stage's output changes for the same inputs
PIOM_STAGE_VERSION = "1"
