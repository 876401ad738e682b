"""A plugin whose import fails: gesturebench must list it as broken and load the others."""

raise RuntimeError("fixture plugin exploded on import")
