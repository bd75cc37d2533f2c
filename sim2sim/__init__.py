"""Simulation side of bat-deploy: the G1 physics in MuJoCo, the in-process lockstep backend, and (later)
the DDS-speaking simulator process, task suites and evaluation."""

from sim2sim.mujoco_backend import Faults, MujocoBackend, Press
from sim2sim.physics import ElasticBand, G1Physics, SimBodies, measure_physics_rate, static_stand_gains

__all__ = [
    "ElasticBand",
    "Faults",
    "G1Physics",
    "MujocoBackend",
    "Press",
    "SimBodies",
    "measure_physics_rate",
    "static_stand_gains",
]
