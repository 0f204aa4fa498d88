"""The simulation engine between the controller library and the GUI / headless runs (MuJoCo)."""
