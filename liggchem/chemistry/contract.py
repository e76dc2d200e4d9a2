"""The contract between the pipeline and a chemistry model.

A model is a :class:`Chemistry` subclass registered by name (:mod:`liggchem.chemistry.registry`).
The pipeline calls it at fixed points of a run; the model never talks to the engine, never
writes a file and imports neither the pipeline nor the LIGGGHTS layer:

- it **reads** what the pipeline hands it: a :class:`ShearContext` (scene, derived values,
  grain diameters) and, after every shear chunk, a :class:`ChunkData` with the tables it asked
  for through :meth:`Chemistry.data_request` (contacts with named pair/gran/local columns, bond
  forces), taken at the chunk's last step;
- it **says what should change** as *intents* (:class:`SetGrainTypes`,
  :class:`SetContactMatrices`, :class:`SetBondCoefficients`, :class:`DeleteBonds`,
  :class:`SetLateralServo`) in a :class:`ChunkUpdate`, with a new time step and the chunk's
  largest change (for adaptive coupling); the LIGGGHTS layer (:mod:`liggchem.liggghts.intents`)
  turns intents into engine commands and decides what needs a full ``run`` set-up;
- it **records** diagnostics in the context's :class:`Record` (rows, arrays, attributes under
  ``/chemistry``); the pipeline persists them in ``results.h5`` after each call.

The base class is the no-chemistry case: it asks for nothing and changes nothing.

In the oedometer tests (``cell.test = "oedometer"`` or ``"oedometer_3d"``, a plugin lists them in
``Plugin.tests``) chemistry sets the clock: there is no shear and no ``acceleration``. From the
assembly at rest the pipeline asks :meth:`Chemistry.chemical_step` for the largest chemical step
within the scene's tolerance, calls :meth:`Chemistry.advance_chemical` with the step it chose
(never longer), applies the intents at once and relaxes the assembly mechanically to rest again.

A model may add stages between consolidation and shear (``stages``): ``"treat"`` opens a
second engine session from the consolidated state with bonds (stock 3.8.0 makes bonds only
in ``read_data``); such a model implements :meth:`Chemistry.treatment`, returning a
:class:`BondedSetup` plan that the LIGGGHTS layer writes as files and commands.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Mapping, Union

import numpy as np
from liggchem.chemistry import registry

if TYPE_CHECKING:
    import pandas as pd

    from liggchem.scene import Derived, Scene


# -- intents: what should change in the engine -----------------------------------------------


@dataclass(frozen=True)
class SetGrainTypes:
    """Give every grain (in id order, ids 1..N) a new atom type; ``previous`` are the types in
    force (only grains whose type changes are sent). Takes effect at the next full run."""

    types: np.ndarray
    previous: np.ndarray


@dataclass(frozen=True)
class SetContactMatrices:
    """Re-issue contact coefficient matrices per type pair (index 0 = walls = type 1), keyed
    ``kn``, ``kt``, ``gamman``, ``gammat``, ``coefficientFriction`` (any subset, in this order)."""

    matrices: Mapping[str, np.ndarray]


@dataclass(frozen=True)
class SetBondCoefficients:
    """Harmonic bond coefficients per bond type: ``K`` (N/m, E = K (r - r0)^2) and ``r0`` (m)."""

    bond_types: np.ndarray
    k_harmonic: np.ndarray
    r0: np.ndarray


@dataclass(frozen=True)
class DeleteBonds:
    """Remove bonds of these types from the topology (their force must be 0 already)."""

    bond_types: np.ndarray


@dataclass(frozen=True)
class SetLateralServo:
    """New lateral servo settings: speed cap (m/s), proportional and integral gains (engine units)
    of the sigma3 walls (left, right); ``mid``: (vel_max, kp, ki) of the 3D triaxial cell's sigma2
    walls (front, back), which hold their own target (None: the biaxial cell, no such walls)."""

    vel_max: float
    kp: float
    ki: float
    mid: tuple[float, float, float] | None = None


Intent = Union[SetGrainTypes, SetContactMatrices, SetBondCoefficients, DeleteBonds, SetLateralServo]


@dataclass
class ChunkUpdate:
    """What a model wants done after a chunk.

    intents : engine changes, applied in order before the next chunk.
    needs_setup : force a full ``run`` next (the LIGGGHTS layer adds the cases that need one).
    timestep : a new time step (s), or None to keep it.
    change : the largest change the chunk made to the model state (xi, or relative contact or
        bond stiffness), which drives adaptive coupling; None when the model does not say.
    max_next_steps : end the next chunk after at most this many steps (>= 1), e.g. where the model
        predicts that a bond fails; honoured below ``shear.min_chunk_steps`` and with fixed
        chunks, for that one chunk only (adaptive coupling plans the chunk after it as if the
        capped chunk had had its planned length). None: no cap.
    """

    intents: list[Intent] = field(default_factory=list)
    needs_setup: bool = False
    timestep: float | None = None
    change: float | None = None
    max_next_steps: int | None = None


# -- what the model reads ------------------------------------------------------------------------


@dataclass(frozen=True)
class DataRequest:
    """What the model needs at the end of the next chunk.

    contacts : pair/gran/local keywords (e.g. ``"id force_normal delta"``) whose columns the
        model reads, or None. They must be a subset of the session's contact compute
        (:attr:`Chemistry.contact_keywords`).
    bonds : the bond table (types, end atoms, length, tension-positive normal force).
    """

    contacts: str | None = None
    bonds: bool = False


@dataclass
class ChunkData:
    """Tables the pipeline read at a chunk's last step ``step`` (None when not requested).

    contacts : one row per grain-grain contact, columns named as in
        :func:`liggchem.liggghts.dumps.pair_gran_local_columns` (``id1``, ``id2``, ``fnx`` ...,
        ``delta``, ``contact_area``), in no fixed order.
    bonds : one row per bond in the topology: ``bond_type``, ``id1``, ``id2``, ``length_m``,
        ``force_N`` (tension positive).
    """

    step: int
    contacts: "pd.DataFrame | None" = None
    bonds: "pd.DataFrame | None" = None


@dataclass
class Record:
    """Diagnostics a model records during one call; the pipeline writes them to results.h5.

    ``append(group, row)`` adds rows to the column datasets of ``group`` (a mapping of
    name -> scalar or array; arrays with a leading row axis); ``replace(path, array)`` rewrites
    one dataset; ``attrs(group, mapping)`` sets attributes. Paths are relative to the file root
    and by convention start with ``chemistry/``.
    """

    operations: list[tuple[str, str, Any]] = field(default_factory=list)

    def append(self, group: str, row: Mapping[str, Any]) -> None:
        self.operations.append(("append", group, {k: np.atleast_1d(np.asarray(v)) for k, v in row.items()}))

    def replace(self, path: str, array: Any) -> None:
        self.operations.append(("replace", path, np.asarray(array)))

    def attrs(self, group: str, values: Mapping[str, Any]) -> None:
        self.operations.append(("attrs", group, dict(values)))

    def take(self) -> list[tuple[str, str, Any]]:
        """The operations recorded so far (and forget them)."""
        out, self.operations = self.operations, []
        return out


@dataclass
class ShearContext:
    """What the pipeline knows at the start of the shear stage."""

    scene: "Scene"
    derived: "Derived"
    step0: int
    h0: float
    w0: float
    diameters: np.ndarray
    record: Record = field(default_factory=Record)
    d0: float | None = None
    """The 3D triaxial cell's depth (y) at the start of shear (m); None in the biaxial cell."""
    ranks: int = 1
    """MPI ranks the engine runs on (as it reported them)."""
    watch: bool = False
    """The stage runs the engine-side bond watch in its chunks (:meth:`Chemistry.bond_watch`)."""


@dataclass(frozen=True)
class ConsolidatedState:
    """The consolidated specimen handed to a model's treatment (grains in id order 1..N).

    positions, velocities, omega : (N, 3) arrays (m, m/s, rad/s); diameters : (N,) (m);
    walls : wall positions (m): (x_left, x_right, y_bottom, y_top) in the biaxial cell, (x_left,
    x_right, y_front, y_back, z_bottom, z_top) in the 3D triaxial cell (axial = z)."""

    positions: np.ndarray
    velocities: np.ndarray | None
    omega: np.ndarray | None
    diameters: np.ndarray
    walls: tuple[float, ...]


@dataclass
class BondedSetup:
    """A treatment's plan for the bonded engine session (written by :mod:`liggchem.liggghts.bonded`).

    i, j : 0-based grains of each bond (bond k has bond type k + 1); r0, k_harmonic : per bond.
    grain_types : atom type per grain; n_types : atom types in use (walls included);
    matrices : the five contact matrices; timestep : the bonded time step (s); servo : lateral
    (vel_max, kp, ki) at that step; settle_steps : steps of settling at sigma0 before shear;
    ghost_cutoff : ghost-atom cutoff covering the longest bond (m) or None;
    contact_keywords : the pair/gran/local compute of the bonded session (or None);
    servo_mid : the 3D triaxial cell's sigma2 walls' (vel_max, kp, ki) at that step (None in 2D).
    """

    i: np.ndarray
    j: np.ndarray
    r0: np.ndarray
    k_harmonic: np.ndarray
    grain_types: np.ndarray
    n_types: int
    matrices: Mapping[str, np.ndarray]
    timestep: float
    servo: tuple[float, float, float]
    settle_steps: int
    ghost_cutoff: float | None
    contact_keywords: str | None
    notes: list[str] = field(default_factory=list)
    servo_mid: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class BondWatchRequest:
    """The bonds whose tension the engine checks during the next shear chunk (:meth:`Chemistry.bond_watch`;
    the MICP model's ``micp.bond_watch``, docs/bondwatch.md).

    bond : the model's bond index of each watched bond (told back through :meth:`Chemistry.watch_hit`).
    id1, id2 : atom ids (1-based) of its ends.
    r0, k_harmonic, capacity : rest length (m), harmonic K in force (N/m, tension 2 K (r - r0)) and
        tensile capacity sigma_t A_b (N) with the radius in force: it fails at r0 + capacity / (2 K).
    near, every : the fraction of the failure stretch from which a bond is checked every step, and the
        steps between checks before (micp.watch_near, micp.watch_every).
    dims : 2 (monolayer, z = 0) or 3.
    guarded : ``micp.watch_guard`` > 0: (id1, id2, r0, k_harmonic, capacity, fraction) of every other
        intact bond; the chunk also ends when one's tension passes ``fraction`` of its capacity, checked
        every ``guard_every`` steps (``micp.watch_guard_every``; 0: with every check of the watched bonds).
    lead_steps, timestep : ``micp.watch_lead`` and the engine's time step (s): the near and guard tests
        extrapolate each bond's length over lead_steps times the steps to their next evaluation.
    guard_bond : the model's bond index of each guarded bond: a guarded bond past its guard is then
        watched from there on within the chunk (None: a guard ends the chunk, and the check there
        selects it).
    """

    bond: np.ndarray
    id1: np.ndarray
    id2: np.ndarray
    r0: np.ndarray
    k_harmonic: np.ndarray
    capacity: np.ndarray
    near: float
    every: int
    dims: int
    guarded: tuple | None = None
    guard_every: int = 0
    lead_steps: float = 0.0
    timestep: float = 0.0
    guard_bond: np.ndarray | None = None


@dataclass(frozen=True)
class Column:
    """A column of the model's own in the macro table (``macro.csv``, ``/macro``, ``Run.macro``): its
    ``name``, ``unit`` (``"1"``: dimensionless), a one-line ``description`` and ``plot``, the stem of
    the figure that draws it against the axial strain (``run.plot()[plot]``, ``plots/PLOT.png``;
    None: not drawn). The description is the figure's axis label."""

    name: str
    unit: str
    description: str
    plot: str | None = None


class Chemistry:
    """A chemistry model; the base class is the no-chemistry case."""

    name = "none"
    #: keywords of the ``compute pair/gran/local`` the session defines before its first run
    #: (None: no contact compute); :meth:`data_request` may ask for a subset of its columns
    contact_keywords: str | None = None
    #: chemical seconds per mechanical second during shear (0: no chemical clock)
    acceleration: float = 0.0
    #: stages between consolidation and shear, by name ("treat": a bonded second session)
    stages: tuple[str, ...] = ()
    #: the model's own macro columns, after the cell's mechanics columns (:meth:`state_columns`)
    columns: tuple[Column, ...] = ()

    def after_consolidation(self, ctx: ShearContext) -> ChunkUpdate:
        """Called once before the shear stage."""
        return ChunkUpdate()

    def predicted_change(self, steps: int, dt: float) -> float | None:
        """The largest change a first chunk of ``steps`` steps of ``dt`` s would make (the adaptive
        coupling's measure), predicted before any chunk ran; None when the model cannot say.
        Adaptive coupling shortens the first chunk when this exceeds its tolerance."""
        return None

    def data_request(self) -> DataRequest:
        """The tables the model reads at the end of the next chunk."""
        return DataRequest()

    def within_chunk(self, step: int, steps: int) -> list[tuple[int, list[Intent]]]:
        """Intents to apply inside the next chunk (steps ``step`` to ``step + steps``), as
        ``(offset, intents)`` with 0 < offset < steps: the pipeline splits the chunk there
        (``run k pre no post no`` segments, so nothing but these changes happens in between)."""
        return []

    def after_chunk(self, ctx: ShearContext, data: ChunkData, chunk_time: float) -> ChunkUpdate:
        """Called after every shear chunk of mechanical duration ``chunk_time`` (s)."""
        return ChunkUpdate()

    # -- the chemistry-clocked step of the oedometer (creep) tests ---------------------------------

    def chemical_step(self, ctx: ShearContext, data: ChunkData, tolerance: float) -> float | None:
        """Creep tests: the largest chemical step (s) from the state ``data`` describes (the assembly at
        rest, the tables :meth:`data_request` asked for) whose change of the model's state stays within
        ``tolerance`` (the measure of :attr:`ChunkUpdate.change`). ``inf`` or None: the chemistry sets
        no limit (the pipeline's first-step and step-growth rules alone choose the step)."""
        return None

    def advance_chemical(self, ctx: ShearContext, data: ChunkData, dt_chem: float) -> ChunkUpdate:
        """Creep tests: advance the state by ``dt_chem`` chemical seconds (at most the last
        :meth:`chemical_step`) with the contacts of ``data`` held; the update's intents are applied at
        once (the pipeline relaxes to rest after them, so no staging is needed) and its ``change`` is
        recorded. Called once per chemical step; :meth:`state_columns` then describes the new state."""
        return ChunkUpdate()

    def state_columns(self) -> dict[str, float]:
        """The value of each of :attr:`columns` in force now (for the macro rows); none without chemistry."""
        return {}

    def attrs(self) -> dict[str, Any]:
        """Metadata recorded in the root of results.h5 (model, clock factor, ...)."""
        return {"chemistry_model": self.name, "time_acceleration": self.acceleration}

    # -- bonds checked inside the engine (optional; the MICP model's micp.bond_watch) --------------

    def bond_watch(self, ctx: ShearContext) -> BondWatchRequest | None:
        """The bonds whose tension the engine checks during the next shear chunk, or None (the
        chunk runs to its planned end); ``ctx`` says whether the stage runs the watch and on how many
        MPI ranks (:attr:`ShearContext.watch`, :attr:`ShearContext.ranks`). With a request the chunk ends in the step a watched bond
        passes its critical length (or a guarded one its guard length); the model is then told which
        (:meth:`watch_hit`) and :meth:`after_chunk` runs at that step, where it breaks them."""
        return None

    def watch_hit(self, bonds: np.ndarray) -> None:
        """The engine's watch ended the chunk because ``bonds`` (the request's ``bond`` indices)
        passed their critical length. Called only for a model whose :meth:`bond_watch` asked."""
        raise NotImplementedError(f"chemistry model '{self.name}' asked for a bond watch but has no watch_hit")

    def treatment(self, state: ConsolidatedState, record: Record) -> BondedSetup:
        """The bonded session's plan (models with ``"treat"`` in :attr:`stages`)."""
        raise NotImplementedError(f"chemistry model '{self.name}' has no treatment stage")

    # -- checkpoints (see liggchem.checkpoints) ---------------------------------------

    def get_state(self) -> dict[str, Any]:
        """Everything :meth:`after_chunk` needs to continue, for a checkpoint.

        A flat mapping name -> numpy array or JSON value (number, string, bool, list), taken
        between chunks after the last update was applied, so it describes the engine state the
        restart file holds.
        """
        return {}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`get_state` output (on a model built from the same scene)."""

    def resume_intents(self) -> list[Intent]:
        """Intents that rebuild the model's engine state after a restart: material matrices, bond
        coefficients, servo gains -- whatever the model changed since the decks were rendered."""
        return []


def for_scene(scene: "Scene", derived: "Derived | None" = None) -> Chemistry:
    """The chemistry model a scene selects (from the registry)."""

    model = scene.chemistry.model
    if model == registry.NO_CHEMISTRY:
        return Chemistry()
    return registry.get(model).model_class()(scene, derived)
