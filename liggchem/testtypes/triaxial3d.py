"""The 3D triaxial test (``cell.test = "triaxial_3d"``): a cuboid sheared at sigma3 (and sigma2).

Isotropic consolidation of the cuboid to sigma0 by six servo walls, then the platens close at the
strain rate of the inertial number while left/right hold sigma3 and front/back sigma2 (conventional
triaxial, or true triaxial with ``shear.intermediate_stress``; docs/triaxial3d.md).

Its own section is the probe's ``[probe]``: ``probe.at`` lists the axial strains at which the shear
pauses for small-strain probes (docs/smallstrain.md).
"""

from liggchem.testtypes.contract import TestType
from liggchem.testtypes.cuboid import Cuboid
from liggchem.testtypes.probe import Probe
from liggchem.testtypes.shear import ShearStage

TEST = TestType("triaxial_3d", "triaxial shear of a 3D cuboid (conventional or true triaxial)", Cuboid(), ShearStage(),
                section=Probe)
