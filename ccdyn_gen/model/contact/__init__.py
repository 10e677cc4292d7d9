"""Contact of the robot with its world (docs/contact.md): obstacles (obstacles.py), the force
law (law.py), and the stations, forces and generalized force with its derivatives
(model.py)."""
from .law import Contact
from .model import (ContactForces, ContactModel, Stations, contact_stations,
                    default_stations_per_arc)
from .obstacles import Cylinder, Obstacle, Plane, Sphere, Tube

__all__ = ["Contact", "ContactForces", "ContactModel", "Cylinder", "Obstacle", "Plane",
           "Sphere", "Stations", "Tube", "contact_stations", "default_stations_per_arc"]
