"""Between the control process and the console: telemetry ring, command messages, layout.

Both sides import these modules and nothing else to talk to each other.
"""
