"""The command line: argv in, each subcommand's options parsed once into typed objects and
handed to the library; exit status and messages out. ``python -m postproc.cli`` runs it."""
