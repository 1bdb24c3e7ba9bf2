"""Runtime: the plumbing every stage runs on — compiled kernels, worker processes and the
shared-memory rings between them; it takes nothing of the pipeline."""
