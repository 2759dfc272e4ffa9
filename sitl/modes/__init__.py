"""The autopilot's modes that keep state of their own, one module each, as PX4's navigator
has them (``mission.cpp``, ``rtl.cpp``, ...): each is a class over its autopilot, whose
guidance (fly, hold, land), fence, parameters and messages it uses."""
