"""Rig data in, friction out: WITSML / LAS / CSV import, rig states, quasi-static torque and
drag over depth, friction calibration and broomstick plots.

Heavy or optional libraries (lxml, lasio, scipy.optimize, matplotlib) are imported inside the
modules that need them, so ``import drillsim`` stays light.
"""
