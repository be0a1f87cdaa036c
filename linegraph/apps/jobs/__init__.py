"""The library side of each command that writes a run folder: ``linegraph simulate``
(:mod:`.simulate`) and ``linegraph marina`` (:mod:`.marina`). Each has one typed config whose
defaults are the command's, and one function that runs it through :func:`linegraph.apps.pipeline.run_job`."""
