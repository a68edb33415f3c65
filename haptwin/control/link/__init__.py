"""Between the two arms: what each sends the other (``packets``), the delay, jitter and
loss emulation (``delay``), the in-process lockstep carrier (``lockstep``), and the
passivity layer (two-layer tanks, TDPA) at the link's boundary. The shared-memory and
network carriers are in ``control.ipc``."""
