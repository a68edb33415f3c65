"""The one arm loop that ticks every arm, simulated or real (``arm_loop.ArmLoop``): its
start-up phases and confirmations, the two sides' laws composed, the safety stage, the
watch of the robot's replies, latched stops, and the record it sends the other arm."""
