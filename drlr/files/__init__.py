"""Files drlr reads and writes: safe loading, YAML, single output files, paths and names."""
