"""The biaxial test (``cell.test = "biaxial"``, the default): the paper's quasi-2D cell sheared at sigma3.

Isotropic consolidation of the monolayer to sigma0, then the platens close at the strain rate of the
inertial number while the lateral walls hold sigma3 (Bista, Panthi & Hu 2022, section 2.3).

Its own section is the probe's ``[probe]``: ``probe.at`` lists the axial strains at which the shear
pauses for small-strain probes (docs/smallstrain.md).
"""

from liggchem.testtypes.contract import TestType
from liggchem.testtypes.monolayer import Monolayer
from liggchem.testtypes.probe import Probe
from liggchem.testtypes.shear import ShearStage

TEST = TestType("biaxial", "biaxial shear of the quasi-2D monolayer (the paper's cell)", Monolayer(), ShearStage(),
                section=Probe)
