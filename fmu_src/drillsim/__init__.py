"""drillsim: first-principles directional-drilling simulator for control design.

The physics core (this package) is shared by the FMUs, the command line and the tests.
Internally everything is SI; oilfield units appear only at the edges.
"""

__version__ = "0.1.0"
