"""Training: the typed run configuration (schema, defaults, presets, migration of old files), the loop
(collect / learn / evaluate), populations, run directories and checkpoints."""
