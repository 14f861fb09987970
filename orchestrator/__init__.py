"""shimmy-cosim orchestrator: command line and studies on top of the FMUs."""
