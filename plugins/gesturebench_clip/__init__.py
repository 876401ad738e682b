"""Built-in gesturebench plugin (being written)."""
