"""The coupling laws: one pure function per equation of the paper (eqs. 1, 3-6, the joint
PD of §IV-A, the negotiation, minimum-jerk paths), and their compiled twins
(``kernels``, checked against the laws in the tests)."""
