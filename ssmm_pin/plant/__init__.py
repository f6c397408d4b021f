"""The world: wheel-terrain contact, terrain friction map, slip disturbances, the simulator."""

from ssmm_pin.dynamics.contact import ContactParams, WheelContactModel
from ssmm_pin.plant.disturbances import SpeedDisturbance
from ssmm_pin.plant.simulator import Plant
from ssmm_pin.plant.terrain import SURFACES, Patch, Terrain
from ssmm_pin.plant.world import Measurement, WorldSetup

__all__ = [
    "SURFACES",
    "ContactParams",
    "Measurement",
    "Patch",
    "Plant",
    "SpeedDisturbance",
    "Terrain",
    "WheelContactModel",
    "WorldSetup",
]
