"""The run floor: a plan's stages executed into a run folder (:mod:`.runner`), the cells'
segmentations copied beside their results (:mod:`.segmentations`), and ``cache explain``
(:mod:`.explain`), which compares a stage's key inputs with what the cache holds."""
