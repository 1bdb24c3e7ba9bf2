"""hexapod-post job service: REST API, durable job store, workers (see docs/service.md)."""
