"""Version of the simulator model (bump when the simulated physics or file output changes)."""
SIM_VERSION = "1.0.0"
