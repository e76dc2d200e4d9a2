"""Quantities that follow from a scene (stiffness, masses, time step, loading rate, servo gains).

Every run records them (``deck.json``, results.h5). :func:`check_consistency` validates what the
derived values imply and names the scene field a user would change.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from liggchem import plugins
from liggchem.errors import SceneError

if TYPE_CHECKING:
    from liggchem.scene.schema import Scene


@dataclass(frozen=True)
class Derived:
    """Quantities that follow from a scene (SI), recorded with every run."""

    thickness: float        # slab thickness t (m); NaN in the 3D triaxial cell (no slab)
    kn: float               # monolayer normal stiffness (N/m)
    ks: float               # monolayer shear stiffness (N/m)
    m_min: float            # lightest grain (kg)
    m_mean_pair: float      # effective mass of two mean grains (kg), for damping
    gamma_n: float          # hooke/stiffness gamman (1/s, multiplied by m_eff in the engine)
    timestep: float         # s
    skin: float             # m
    strain_rate: float      # 1/s, from the inertial number at sigma3
    shear_steps: int        # steps to reach axial_strain_end
    rest_velocity: float    # m/s, v_rms threshold for "at rest"
    lateral_vel_max: float  # m/s, lateral servo speed cap (never reached in practice)
    lateral_kp: float       # LIGGGHTS servo kp of the lateral walls
    lateral_ki: float       # LIGGGHTS servo ki of the lateral walls (1/s)

    def to_dict(self) -> dict[str, float]:
        return dict(self.__dict__)

    def rows(self) -> list[tuple[str, float, str, str]]:
        """(name, value, unit, meaning) of every value, in field order; what ``liggchem check`` prints.
        A 3D cell has no slab: its ``thickness`` row is left out."""
        return [(name, value, *DERIVED_UNITS[name]) for name, value in self.__dict__.items()
                if not (name == "thickness" and value != value)]


DERIVED_UNITS: dict[str, tuple[str, str]] = {
    "thickness": ("m", "slab thickness of the monolayer"),
    "kn": ("N/m", "contact normal stiffness"),
    "ks": ("N/m", "contact shear stiffness"),
    "m_min": ("kg", "lightest grain"),
    "m_mean_pair": ("kg", "effective mass of two mean grains (damping)"),
    "gamma_n": ("1/s", "normal damping coefficient"),
    "timestep": ("s", "time step"),
    "skin": ("m", "neighbour skin"),
    "strain_rate": ("1/s", "axial strain rate of the shear, from the inertial number"),
    "shear_steps": ("", "steps to the shear's end strain"),
    "rest_velocity": ("m/s", "rms grain speed below which the cell is at rest"),
    "lateral_vel_max": ("m/s", "lateral servo speed cap"),
    "lateral_kp": ("", "lateral servo proportional gain"),
    "lateral_ki": ("1/s", "lateral servo integral gain"),
}
"""The unit and meaning of each :class:`Derived` value (a test in tests/ keeps it complete)."""


def stable_timestep(m_min: float, k_max: float, safety: float) -> float:
    """dt = safety * sqrt(m_min / k_max) (docs/physics.md section 1.4)."""
    return safety * math.sqrt(m_min / k_max)


def derive(scene: "Scene", k_max: float | None = None) -> Derived:
    """Derive stiffness, masses, time step and loading rate from a scene (its test type's cell does).

    ``k_max`` overrides the stiffest spring (contact or bond) when chemistry
    has stiffened contacts; by default it is the undegraded contact stiffness.
    """
    return test_type(scene).derive(scene, k_max)


def test_type(scene: "Scene"):
    """The scene's test type (:class:`liggchem.testtypes.contract.TestType`), from the registry."""
    return plugins.TESTS.get(scene.cell.test)


def usable_timestep(scene: "Scene", m_min: float, k_max: float) -> float:
    """The stable time step, or a refusal naming the field when it is beyond floating point (a grain
    mass, safety factor or stiffness of 1e-300 or 1e300: d_min = 1e-300 m gives m_min = 0)."""
    dt = stable_timestep(m_min, k_max, scene.numerics.timestep_safety)
    if 1e-100 < dt < math.inf:  # the servo gains divide by dt^2
        return dt
    cell, c = scene.cell, scene.contact
    if scene.numerics.timestep_safety < 1e-6:
        field, value = "numerics.timestep_safety", scene.numerics.timestep_safety
    elif not m_min > 1e-150:  # the mass underflows: a grain size or density no grain has
        field, value = ("cell.d_min", cell.d_min) if cell.d_min < 1e-6 else ("cell.density", cell.density)
    else:  # the stiffness overflows
        field, value = ("contact.kn_3d", c.kn_3d) if c.kn_3d is not None else ("contact.kn_2d", c.kn_2d)
    raise SceneError(field, value, "a value for which the grains' mass, contact stiffness and safety factor give "
                     f"a time step between 1e-100 s and infinity (here dt = {dt:g} s)")


def check_finite(scene: "Scene", *values: float) -> None:
    """Damping, strain rate and servo gains must be finite numbers for a deck; a grain size or
    density beyond floating point (density 1e-300 kg/m^3 gives an infinite servo gain) is refused."""
    if all(math.isfinite(v) for v in values):
        return
    cell, c = scene.cell, scene.contact
    k_field = ("contact.kn_3d", c.kn_3d) if c.kn_3d is not None else ("contact.kn_2d", c.kn_2d)
    field, value = (("cell.density", cell.density) if cell.density < 1.0 else
                    k_field if k_field[1] > 1e20 else ("cell.d_min", cell.d_min))
    raise SceneError(field, value, "a value for which the damping, strain rate and servo gains are finite numbers")


def shear_step_count(strain: float, rate: float, dt: float) -> int:
    """Steps of the shear stage; absurd inputs (a vanishing time step or rate) give a count past
    MAX_SHEAR_STEPS, which check_consistency refuses naming the field, not an overflow."""
    n = strain / (rate * dt) if rate * dt > 0 else math.inf
    return int(math.ceil(min(n, 1e18)))


def grain_length(scene: "Scene") -> float:
    """The length the servo gains and rates scale with: the slab thickness t in the monolayer,
    the mean diameter d_bar in the cuboid (force per contact ~ sigma t d or sigma d^2): the cell's."""
    return test_type(scene).cell.grain_length(scene)


def intermediate_stress(scene: "Scene") -> float:
    """sigma2 of the 3D triaxial cell: shear.intermediate_stress, or sigma3 (conventional triaxial)."""
    s2 = scene.shear.intermediate_stress
    return float(scene.shear.confining_stress if s2 is None else s2)


def lateral_servo(gain: float, integral_gain: float, sigma3: float, thickness: float, kn: float,
                  dt: float, skin: float) -> tuple[float, float, float]:
    """LIGGGHTS servo settings (vel_max, kp, ki) of the lateral walls from per-step loop gains.

    The servo of ``fix mesh/surface/stress/servo`` moves a wall at
    v = vel_max (kp e + ki int e dt), e = relative force error, and clips |v| at
    vel_max. Its anti-windup (3.8.0) then resets the integral so that the next
    output points the other way: a saturated PI servo chatters at +-vel_max
    and the wall stops following. liggchem therefore sets vel_max to half the
    neighbour-list limit skin/(2 dt), which the needed speeds never approach,
    and chooses kp, ki from dimensionless loop gains: a wall touching grains
    of contact stiffness kn at force sigma3 t d per contact changes its
    relative force by g_p e per step for G_p = g_p sigma3 t d / (kn dt)
    (m/s per unit error), and likewise G_i = g_i sigma3 t d / (kn dt^2).
    The same g_p, g_i then give the same loop dynamics at any stress,
    stiffness, grain size and cell size. Defaults were tuned on the 400-grain
    cell at 1 MPa (sigma3 within 1 % worst case); instability sets in about
    10x above them.
    """
    vmax = 0.5 * skin / (2.0 * dt)
    scale = sigma3 * thickness * thickness / kn  # force per contact / stiffness (m)
    g_p = gain * scale / dt
    g_i = integral_gain * scale / dt**2
    return vmax, g_p / vmax, g_i / vmax


MAX_SHEAR_STEPS = 1_000_000_000
"""Refused above: at the engine's ~10^3-10^4 steps/s a shear stage of 10^9 steps takes days to weeks."""
MIN_CELL_GRAINS_ACROSS = 3.0
"""The generated cell must be at least this many largest diameters wide and high."""
MIN_VOID_RATIO = 0.25
"""Below it the generator cannot place grains without overlaps (2D random close packing: e ~ 0.2)."""
MIN_VOID_RATIO_3D = 0.8
"""The 3D generator's floor (3D random close packing: e ~ 0.56; the faces of a small cell leave room
for fewer grains: measured, 1000 grains at 0.7 and 300 grains at 0.8 kept overlaps, 300 to 3000
grains at 0.85 relaxed in 1-2 s)."""


MAX_CONSOLIDATION_LOOP_GAIN = 0.07
"""Largest per-step loop gain of the stage-1 servo walls (:func:`consolidation_loop_gain`).
Measured (benchmarks/stage1.py, benchmarks/RESULTS.md section 8): 0.061 (the defaults: 0.5 m/s
at 1 MPa, 0.05 m/s at 100 kPa) converges on every cell, seed and rank count run here; 0.09
(0.74 m/s at 1 MPa) converged on two seeds of the paper cell but locked the top wall between
0.6 and 1.3 sigma0 for 1.96 million steps on the third; 0.12 (platens at twice the speed, at 1 MPa
and at 100 kPa), 0.19 (0.158 m/s at 100 kPa), 0.24 (2 m/s at 1 MPa, 10,000 and 40,000 grains) and
0.61 (100 kPa with 0.5 m/s) lock the walls in a limit cycle near twice sigma0 that never
converges."""


def consolidation_loop_gain(scene: "Scene", d: Derived) -> float:
    """The stage-1 servo's loop gain per step, g = vel_max kp kn dt / (sigma0 t^2).

    The servo moves a wall at v = vel_max kp e (e the relative force error, clipped at
    vel_max); a wall pressing grains of stiffness kn at the force sigma0 t d per contact (d ~ t)
    changes e by g e per step (the lateral servo's rule, :func:`lateral_servo`)."""
    c = scene.consolidation
    return c.vel_max * c.kp * d.kn * d.timestep / (c.stress * grain_length(scene) ** 2)


def check_consolidation_servo(scene: "Scene", d: Derived) -> None:
    """Refuse stage-1 servo settings whose loop gain exceeds MAX_CONSOLIDATION_LOOP_GAIN, naming
    the field the user set (consolidation.vel_max or .kp, else consolidation.stress: the default
    0.5 m/s is the speed for 1 MPa)."""
    g = consolidation_loop_gain(scene, d)
    if g <= MAX_CONSOLIDATION_LOOP_GAIN:
        return
    c, defaults = scene.consolidation, type(scene.consolidation)()
    fastest = c.vel_max * MAX_CONSOLIDATION_LOOP_GAIN / g  # g is proportional to vel_max
    field, value = (("consolidation.vel_max", c.vel_max) if c.vel_max != defaults.vel_max else
                    ("consolidation.kp", c.kp) if c.kp != defaults.kp else
                    ("consolidation.stress", c.stress) if c.stress != defaults.stress else
                    ("consolidation.vel_max", c.vel_max))
    raise SceneError(field, value, f"stage-1 servo settings with loop gain vel_max*kp*kn*dt/(sigma0*t^2) <= "
                     f"{MAX_CONSOLIDATION_LOOP_GAIN:g} per step (these give {g:.3g}: the walls would lock near "
                     f"2x sigma0 and never converge); here consolidation.vel_max <= {fastest:.3g} m/s at "
                     f"kp = {c.kp:g}, e.g. vel_max 0.5 m/s per MPa of consolidation.stress")


def check_consistency(scene: "Scene") -> Derived:
    """What the derived values imply (cell size, step counts, wall speeds), checked before anything
    runs, each refusal naming the field a user sets; returns the derived values.

    Refused: what the test type's cell refuses (:meth:`liggchem.testtypes.contract.Cell.check`: a void
    ratio its generator cannot reach, inputs of another cell), a generated cell narrower or lower than
    MIN_CELL_GRAINS_ACROSS grains (named: cell.aspect, or cell.n_grains when the aspect is the
    default), more than MAX_SHEAR_STEPS shear steps (named: shear.inertial_number, or
    shear.axial_strain_end, or the grain size when both are defaults), wall speeds at or above the
    neighbour-list limit skin / (2 dt), a stage-1 servo loop gain above MAX_CONSOLIDATION_LOOP_GAIN
    (:func:`check_consolidation_servo`).
    """
    test = test_type(scene)
    d = test.derive(scene)
    cell, sh = scene.cell, scene.shear
    defaults = type(cell)()
    limit = d.skin / (2.0 * d.timestep)
    test.cell.check(scene, d)
    # The cell height is known only after generation; bound it by the expected generated size.
    w_gen, h_gen = test.cell.generated_size(scene)
    if min(h_gen, w_gen) < MIN_CELL_GRAINS_ACROSS * cell.d_max:
        field, value = (("cell.aspect", cell.aspect) if cell.aspect != defaults.aspect
                        else ("cell.n_grains", cell.n_grains))
        raise SceneError(field, value, f"a cell at least {MIN_CELL_GRAINS_ACROSS:g} grains wide and high "
                         f"(this one would be {w_gen:.3g} m wide and {h_gen:.3g} m high for d_max = "
                         f"{cell.d_max:.3g} m: more grains, or an aspect nearer 1)")
    if d.shear_steps > MAX_SHEAR_STEPS:
        stiffness = "contact.kn_3d" if test.dim == 3 else "contact.kn_2d"
        field, value = (("cell.d_min", cell.d_min) if d.timestep < 1e-10 else  # dt from the lightest grain
                        ("shear.inertial_number", sh.inertial_number)
                        if sh.inertial_number != type(sh)().inertial_number else
                        ("shear.axial_strain_end", sh.axial_strain_end)
                        if sh.axial_strain_end != type(sh)().axial_strain_end else ("cell.d_min", cell.d_min))
        raise SceneError(field, value, f"a value that needs at most {MAX_SHEAR_STEPS:.0e} shear steps "
                         f"(this one needs {d.shear_steps:.3g} at dt = {d.timestep:.3g} s, from cell.d_min, "
                         f"cell.density and {stiffness}, and strain rate {d.strain_rate:.3g} 1/s, from "
                         "shear.inertial_number)")
    platen = d.strain_rate * h_gen / 2
    if scene.consolidation.vel_max >= limit:
        raise SceneError("consolidation.vel_max", scene.consolidation.vel_max,
                         f"a speed below skin/(2 dt) = {limit:.4g} m/s")
    check_consolidation_servo(scene, d)
    if platen >= limit:
        field, value = (("cell.n_grains", cell.n_grains) if sh.inertial_number == type(sh)().inertial_number
                        and cell.n_grains != defaults.n_grains else ("shear.inertial_number", sh.inertial_number))
        raise SceneError(field, value, f"a value for which the platens move below skin/(2 dt) = {limit:.4g} m/s "
                         f"(they would move at {platen:.4g} m/s: strain rate {d.strain_rate:.3g} 1/s times half "
                         f"the cell height {h_gen:.3g} m)")
    if scene.consolidation.check_every > scene.consolidation.max_steps:
        raise SceneError("consolidation.check_every", scene.consolidation.check_every,
                         f"a value <= consolidation.max_steps ({scene.consolidation.max_steps})")
    return d
