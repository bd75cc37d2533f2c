"""bat-deploy: run the BAT switching whole-body controller on a Unitree G1 or in MuJoCo."""

__version__ = "0.1.0"
