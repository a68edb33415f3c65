"""Console side: CLI, FastAPI app, viser scene, recorder, study tooling. Never on the 1 kHz path."""
