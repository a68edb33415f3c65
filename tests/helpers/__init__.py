"""Test-only helpers that the product never imports: drivers that wrap a robot's (``arm_wraps``)."""
