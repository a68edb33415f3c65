"""The console's routes, one module per resource; ``server.app`` puts them together."""
