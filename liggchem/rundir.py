"""``Run``: the one reader of a run directory (``lc.Run.open("runs/x")``).

::

    import liggchem as lc
    run = lc.Run.open("runs/x")        # finished, running, killed, or a deck run by hand
    run.status                         # 'finished', 'running', 'interrupted', 'failed in ...', 'unknown'
    run.macro, run.consolidation, run.chunks          # pandas DataFrames (SI units)
    run.chemistry["diagnostics"], run.chemistry.attrs # what the chemistry model recorded
    run.attrs, run.summary, run.scene, run.checkpoint   # run.summary: typed values, shown with units
    run.plot()                         # {"q_axial": Figure, ...}; run.save_plots() writes PNGs
    run.analyze()                      # grain-scale analysis of the run's snapshots (liggchem.analysis)
    run.to_xarray()                    # a table as an xarray Dataset with units (needs xarray)
    run.problems                       # what could not be read, and what was used instead
    lc.Run.compare([run_a, run_b])     # several runs' macro curves in one long DataFrame

In a notebook a Run shows as a table (status, scene, summary with units: :func:`liggchem.notebook.run_html`).

Where each table comes from, best first (``run.sources`` says which was used):

- ``macro``: ``/macro`` of ``results.h5``; else ``macro.csv``; else (a deck run by hand) the
  engine's ``shear_samples.txt`` with ``deck.json``, converted as the co-driver does;
- ``consolidation``: ``/consolidation``; else ``consolidation.csv``; else
  ``consolidation_samples.txt`` with ``deck.json``;
- ``chunks``, ``chemistry``, ``attrs``, ``summary``: ``results.h5`` only (empty without it).

The layout of ``results.h5`` is documented in ``docs/results.md``. The file is opened read-only,
without an HDF5 file lock (so a run still writing it is not disturbed), read and closed at
once; everything read is cached on the object, so a ``Run`` is a snapshot: call
:meth:`Run.refresh` (or open it again) to see a running run advance. A file that cannot be read
(a killed run, a copy in progress, a file truncated) is not an error: the reader falls back as
above, records why in :attr:`Run.problems` and logs it (logger ``liggchem.rundir``: a warning for
an unreadable file, info for a table not written yet).
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Iterable, Iterator, Mapping
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

import numpy as np
import pandas as pd

from liggchem.errors import OutputError
from liggchem import macro, testtypes  # the test-type registry loads the test types' modules on first use
from liggchem.notebook import SUMMARY_LABELS, run_html, summary_html, summary_rows

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from liggchem.checkpoints import Manifest
    from liggchem.scene import Scene

log = logging.getLogger(__name__)

RESULTS = "results.h5"
MACRO_CSV = "macro.csv"
CONSOLIDATION_CSV = "consolidation.csv"
SCENE_TOML = "scene.toml"
CHECKPOINT_MANIFEST = "checkpoint.json"
ENGINE_ERROR = "engine_error.txt"
PLOTS = "plots"
SHEAR_SAMPLES = "shear_samples.txt"
CONSOLIDATION_SAMPLES = "consolidation_samples.txt"
DECK_META = "deck.json"
"""The files of a deck run by hand (the names :mod:`liggchem.liggghts.deck` renders; kept here so
that reading a run never imports the deck renderer)."""

CHUNK_COLUMNS = ["index", "step_start", "step_end", "timestep_s", "wall_s", "change"]
_FIRST = ["chunk", "step", "id", "id1", "id2", "id_lo", "id_hi"]
"""Columns put first in other tables (HDF5 lists datasets by name)."""

class Run:
    """A run directory, read lazily and cached. Make one with :meth:`Run.open`."""

    def __init__(self, path: str | Path):
        self._path = Path(path)
        self._problems: list[str] = []
        self._sources: dict[str, str | None] = {}
        self._tables: dict[str, pd.DataFrame] = {}

    # -- opening -------------------------------------------------------------------------------

    @classmethod
    def open(cls, path: str | Path) -> "Run":
        """Open a run directory: a co-driven run (finished or not) or a deck run by hand.

        Raises :class:`~liggchem.errors.OutputError` when ``path`` is not a directory or holds
        none of the files a run writes (``results.h5``, ``macro.csv``, ``scene.toml``,
        ``deck.json``, ...). Nothing is read until a property is asked for.
        """
        if isinstance(path, Run):
            return path
        p = Path(path)
        if not p.is_dir():
            raise OutputError(f"{p} is not a run directory: {'not a directory' if p.exists() else 'it does not exist'}")
        markers = (RESULTS, MACRO_CSV, CONSOLIDATION_CSV, SCENE_TOML, CHECKPOINT_MANIFEST, DECK_META, SHEAR_SAMPLES)
        if not any((p / name).exists() for name in markers):
            raise OutputError(f"{p} is not a run directory: it holds none of {', '.join(markers)}")
        return cls(p)

    def refresh(self) -> "Run":
        """A fresh reader of the same directory (nothing cached): to follow a running run."""
        return type(self).open(self._path)

    @property
    def path(self) -> Path:
        """The run directory."""
        return self._path

    @property
    def name(self) -> str:
        """The run directory's name (the label of this run in :meth:`compare`)."""
        return self._path.name

    @property
    def problems(self) -> list[str]:
        """What could not be read so far, and what was used instead (one sentence each)."""
        return list(self._problems)

    @property
    def sources(self) -> dict[str, str | None]:
        """For each table read so far, the file it came from (None: nothing to read)."""
        return dict(self._sources)

    def _problem(self, message: str, level: int = logging.INFO) -> None:
        """Record what could not be read (logged once: a warning for an unreadable file, else
        info, since a run still in stage 1 has no macro table yet)."""
        if message not in self._problems:
            self._problems.append(message)
            log.log(level, "%s: %s", self._path, message)

    # -- results.h5 ------------------------------------------------------------------------------

    def _read_h5(self, what: str, fn: Callable[[Any], Any]) -> Any:
        """``fn(file)`` on results.h5 opened read-only and closed at once; None if unreadable."""
        path = self._path / RESULTS
        if not path.exists():
            return None
        try:
            import h5py

            with h5py.File(path, "r", locking=False) as f:
                return fn(f)
        except Exception as exc:  # noqa: BLE001 -- a partial or foreign file is reported, not raised
            self._problem(f"{RESULTS}: cannot read {what} ({type(exc).__name__}: {_one_line(exc)})", logging.WARNING)
            return None

    @cached_property
    def _layout(self) -> dict[str, Any] | None:
        """Attributes of every group and the shape of every dataset (one cheap read)."""

        def read(f) -> dict[str, Any]:
            groups: dict[str, dict[str, Any]] = {"/": _plain_attrs(f.attrs)}
            datasets: dict[str, tuple[int, ...]] = {}

            def visit(name: str, obj) -> None:
                if hasattr(obj, "shape"):
                    datasets[name] = tuple(obj.shape)
                else:
                    groups[name] = _plain_attrs(obj.attrs)

            f.visititems(visit)
            return {"groups": groups, "datasets": datasets}

        return self._read_h5("its layout", read)

    def _has_group(self, group: str) -> bool:
        return self._layout is not None and group in self._layout["groups"]

    def attrs_of(self, group: str) -> dict[str, Any]:
        """The attributes of one group of results.h5 (``"/"``, ``"consolidation"``,
        ``"checkpoints"``, ...) as plain Python values; {} when absent or unreadable."""
        if self._layout is None:
            return {}
        return dict(self._layout["groups"].get(group.strip("/") or "/", {}))

    def _h5_table(self, group: str, order: list[str] | None = None) -> pd.DataFrame | None:
        if not self._has_group(group):
            return None
        columns = self._read_h5(f"/{group}", lambda f: {name: f[group][name][()] for name in f[group]
                                                        if hasattr(f[group][name], "shape")})
        if columns is None:
            return None
        table, note = _frame(columns, order)
        if note:
            self._problem(f"{RESULTS}: /{group} {note}")
        return table

    # -- tables ------------------------------------------------------------------------------

    def _table(self, key: str, readers: list[tuple[str, Callable[[], pd.DataFrame | None]]],
               empty: list[str]) -> pd.DataFrame:
        if key in self._tables:
            return self._tables[key]
        table, source = None, None
        for name, reader in readers:
            table = reader()
            if table is not None:
                source = name
                break
        if table is None:
            self._problem(f"no {key} table: none of {', '.join(n for n, _ in readers)} could be read")
            table = pd.DataFrame({c: pd.Series(dtype=float) for c in empty})
        elif source != readers[0][0] and readers[0][0] == RESULTS:
            self._problem(f"{key} read from {source}, not from {RESULTS}")
        self._tables[key] = table
        self._sources[key] = source
        return table

    @cached_property
    def test(self):
        """The run's test type (:class:`~liggchem.testtypes.contract.TestType`): ``cell.test`` as
        results.h5 or deck.json records it (a run of a liggchem before the test types: biaxial)."""

        name = self.attrs.get("test") or (self._hand_meta() or {}).get("test") or "biaxial"
        return testtypes.get(str(name))

    @property
    def table(self) -> pd.DataFrame:
        """The second stage's table: :attr:`macro` (a shear), :attr:`creep` (an oedometer test), or a
        plug-in test type's (its stage's ``table``)."""
        return self._stage_table(self.test.stage.table)

    @property
    def macro(self) -> pd.DataFrame:
        """The shear stage's macro curve, one row per sample: the columns of ``macro.csv`` (the
        cell's mechanics columns: step, time_mech_s, time_chem_s, eps_axial, eps_vol, sigma1_Pa,
        sigma3_Pa, q_Pa, porosity, coordination, and sigma2_Pa in 3D; then the chemistry model's
        own; SI, compression positive)."""
        columns = list(self.test.cell.layout.macro_columns)
        return self._table("macro", [
            (RESULTS, lambda: self._h5_table("macro", columns)),
            (MACRO_CSV, lambda: self._csv(MACRO_CSV, columns)),
            (SHEAR_SAMPLES, lambda: self._hand_macro()),
        ], columns).copy()

    @property
    def model_columns(self) -> list[dict[str, Any]]:
        """The chemistry model's own macro columns as the run recorded them: {name, unit, description,
        plot} each (:class:`~liggchem.chemistry.contract.Column`); for a run that recorded none (a
        run of liggchem 0.3 or older, a hand run) the chemistry columns its macro table has."""
        text = self.attrs_of("macro").get("model_columns")
        if text is not None:
            try:
                return list(json.loads(text))
            except (TypeError, ValueError) as exc:
                self._problem(f"/macro model_columns: cannot read ({_one_line(exc)})")
        table = self.macro
        legacy = [("mean_xi", "1", "mean dissolved fraction xi (over grains)", None),
                  ("mean_phi", "1", "mean degradation Phi", "phi_axial"), ("bonds_intact", "bonds", "intact bonds",
                                                                          "bonds_axial")]
        return [dict(name=n, unit=u, description=d, plot=p) for n, u, d, p in legacy
                if n in table and (table[n] != 0).any()]

    @property
    def creep(self) -> pd.DataFrame:
        """The creep stage of an oedometer test, one row per chemical step (row 0: the loaded state):
        t_chem_s, dt_chem_s, eps_a (settlement since loading, compression positive), void_ratio,
        sigma_v_Pa, sigma_h_Pa, K0, mean_phi, mean_xi, coordination, fabric_deviator, relax_steps,
        the rest measures ... (docs/results.md)."""
        return self._stage_table("creep")

    @property
    def probe_at(self) -> pd.DataFrame:
        """The small-strain probes of ``probe.at``, one row per instant: of an oedometer test at chemical
        times (t_chem_s, eps_a, mean_phi, void_ratio, ...), of a shear at axial strains (eps_axial_at,
        eps_axial, q_Pa, q_loading_Pa, ...); then G0_Pa, E0_Pa, M0_Pa, nu0, Vs_m_s, Vp_m_s, the linearity
        ratios ... (docs/smallstrain.md); empty when the run probed nothing. Every probe:
        ``run.stage_table("probe")``."""
        return self.stage_table("probe_at")

    def stage_table(self, name: str) -> pd.DataFrame:
        """A table the second stage writes (results.h5 /NAME, else NAME.csv): its own (:attr:`table`) or
        one beside it (an oedometer test's ``"probe_at"`` and ``"probe"``); empty when the run has none."""
        if name != self.test.stage.table and not (self._has_group(name) or (self._path / f"{name}.csv").exists()):
            return pd.DataFrame()
        return self._stage_table(name)

    def _stage_table(self, name: str) -> pd.DataFrame:
        if name == "macro":
            return self.macro
        columns = list(getattr(self.test.stage, "tables", {}).get(name) or self.test.stage.table_columns)
        return self._table(name, [
            (RESULTS, lambda: self._h5_table(name, columns)),
            (f"{name}.csv", lambda: self._csv(f"{name}.csv", columns)),
        ], columns).copy()

    @property
    def consolidation(self) -> pd.DataFrame:
        """Stage 1, one row per sample: step, time_mech_s, the cell's dimensions and wall stresses
        (m, Pa), porosity, coordination, v_rms_m_s."""
        columns = list(self.test.cell.layout.consolidation_columns)
        return self._table("consolidation", [
            (RESULTS, lambda: self._h5_table("consolidation", columns)),
            (CONSOLIDATION_CSV, lambda: self._csv(CONSOLIDATION_CSV, columns)),
            (CONSOLIDATION_SAMPLES, lambda: self._hand_consolidation()),
        ], columns).copy()

    @property
    def chunks(self) -> pd.DataFrame:
        """One row per co-driver chunk of the shear stage: index, step_start, step_end,
        timestep_s, wall_s, change (the model's change measure; NaN when it gives none)."""
        return self._table("chunks", [(RESULTS, lambda: self._h5_table("chunks", CHUNK_COLUMNS))],
                           CHUNK_COLUMNS).copy()

    def _csv(self, name: str, order: list[str]) -> pd.DataFrame | None:
        path = self._path / name
        if not path.exists():
            return None
        try:
            table = pd.read_csv(path, comment="#")
        except Exception as exc:  # noqa: BLE001 -- e.g. empty or cut in the middle of a line
            self._problem(f"{name}: cannot read ({type(exc).__name__}: {_one_line(exc)})")
            return None
        return table[[c for c in order if c in table] + [c for c in table if c not in order]]

    def _hand_meta(self) -> dict[str, Any] | None:
        path = self._path / DECK_META
        if not path.exists():
            return None
        try:
            return json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            self._problem(f"{path.name}: cannot read ({_one_line(exc)})")
            return None

    def _hand_macro(self) -> pd.DataFrame | None:
        """A deck run by hand: the shear samples converted as the co-driver converts them."""

        samples = self._path / SHEAR_SAMPLES
        meta = self._hand_meta()
        if not samples.exists() or meta is None:
            return None
        try:
            layout = self.test.cell.layout
            rows, _ = macro.read_samples(samples, columns=layout.sample_columns)
            if not len(rows):
                self._problem(f"{samples.name} holds no samples yet")
                return None
            start = macro.read_shear_start(samples)
            if start["start"] is not None:  # the start of shear, recorded in the title
                rows = np.vstack([start["start"][None, :], rows])
            table = layout.shear(rows, start, self.test.cell.solid_of_meta(meta), meta["n_grains"])
            table["time_mech_s"] = (table["step"] - start["step0"]) * meta["timestep_s"]
            peak = macro.read_peak(samples)  # the engine's running peak, appended at the end of the deck
            if peak is not None and "H" in peak:
                table.attrs["peak"] = {**peak, "eps_axial": (start["H0"] - peak["H"]) / start["H0"]}
        except (OSError, ValueError, KeyError) as exc:
            self._problem(f"{samples.name}: cannot convert ({type(exc).__name__}: {_one_line(exc)})")
            return None
        return table

    def _hand_consolidation(self) -> pd.DataFrame | None:

        samples = self._path / CONSOLIDATION_SAMPLES
        meta = self._hand_meta()
        if not samples.exists() or meta is None:
            return None
        try:
            layout = self.test.cell.layout
            rows, _ = macro.read_samples(samples, columns=layout.sample_columns)
            return layout.consolidation(rows, self.test.cell.solid_of_meta(meta), meta["n_grains"])
        except (OSError, ValueError, KeyError) as exc:
            self._problem(f"{samples.name}: cannot convert ({type(exc).__name__}: {_one_line(exc)})")
            return None

    @cached_property
    def chemistry(self) -> "ChemistryTables":
        """What the chemistry model recorded under ``/chemistry``: a mapping of table name
        (``diagnostics``, ``grains``, ``bonds``, ``ledger``, as present) to DataFrame, with
        ``.attrs`` (the ``/chemistry`` attributes) and ``.model`` (the scene's model name)."""
        return ChemistryTables(self)

    # -- attributes ---------------------------------------------------------------------------

    @property
    def attrs(self) -> dict[str, Any]:
        """The root attributes of results.h5 (versions, scene, units, clocks, status, ...) as
        plain Python values (booleans are stored as 0/1); {} without a readable file."""
        return self.attrs_of("/")

    @property
    def summary(self) -> "Summary":
        """The measured numbers of ``/summary`` (peak_q_Pa, eps_axial_at_peak, ..., finished): a
        :class:`Summary` (a dict) with typed values (``finished`` a bool, not the stored 0/1), shown
        with labels and units; empty when the run did not get to write them."""
        return Summary(self.attrs_of("summary"))

    @cached_property
    def scene(self) -> "Scene":
        """The run's scene, validated (from scene.toml, else the ``scene_toml`` attribute).

        Raises :class:`~liggchem.errors.SceneError` if it no longer validates, and
        :class:`~liggchem.errors.OutputError` if the run directory holds no scene."""
        from liggchem.scene import Scene

        path = self._path / SCENE_TOML
        if path.exists():
            return Scene.load(path)
        text = self.attrs.get("scene_toml")
        if text:
            import tomllib

            return Scene.load(tomllib.loads(text))
        raise OutputError(f"{self._path} holds no scene ({SCENE_TOML} missing and no scene_toml in {RESULTS})")

    @property
    def status(self) -> str:
        """'finished', 'running', 'interrupted', 'failed in CHUNK: REASON', or 'unknown'.

        From the ``status`` attribute; without a readable results.h5, 'failed ...' when the run
        left ``engine_error.txt``, else 'unknown' (always for a deck run by hand). A run killed
        without a chance to write its status (SIGKILL, power loss) stays 'running': compare
        with the clock, or continue it with ``lc.resume``."""
        status = self.attrs.get("status")
        if isinstance(status, str) and status:
            return status
        error = self._path / ENGINE_ERROR
        if error.exists():
            fields = dict(line.split(": ", 1) for line in error.read_text().splitlines()[:2] if ": " in line)
            return f"failed in {fields.get('chunk', '?')}: {fields.get('reason', 'see ' + ENGINE_ERROR)}"
        return "unknown"

    @cached_property
    def checkpoint(self) -> "Manifest | None":
        """The last complete checkpoint (:class:`~liggchem.checkpoints.Manifest`), or None."""
        if not (self._path / CHECKPOINT_MANIFEST).exists():
            return None
        from liggchem.checkpoints import CheckpointError, read_manifest

        try:
            return read_manifest(self._path)
        except CheckpointError as exc:
            self._problem(_one_line(exc))
            return None

    # -- plots --------------------------------------------------------------------------------

    def plot(self) -> dict[str, "Figure"]:
        """The run's figures (object-oriented matplotlib, no backend touched), the test type's: a shear's
        ``q_axial``, ``volumetric_axial``, and ``phi_axial`` / ``bonds_axial`` when chemistry changed
        them; an oedometer test's creep figures. {} when there is nothing to draw."""
        return self.test.stage.figures(self, title=self.name)

    def save_plots(self, directory: str | Path | None = None) -> list[Path]:
        """Write :meth:`plot`'s figures as PNG files into ``directory`` (default RUN/plots)."""
        out = Path(directory) if directory is not None else self._path / PLOTS
        figures = self.plot()
        if not figures:
            return []
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"cannot create {out}: {exc.strerror or exc}") from None
        written = []
        for name, fig in figures.items():
            path = out / f"{name}.png"
            fig.savefig(path)
            written.append(path)
        return written

    # -- grain scale and labelled data -----------------------------------------------------------

    def analyze(self, min_contacts: int | None = None, dim: int | None = None):
        """The grain-scale analysis of the run's snapshots, as ``liggchem analyze --run`` makes it: a
        :class:`liggchem.analysis.Analysis` (``.summary``: one row per snapshot, coordination, fabric,
        contact forces; ``.table("contacts" | "grains" | "walls" | "bonds" | "force_pdf")``;
        ``.units(name)``: each column's unit; ``.write(out)``). The snapshots are the ``dumps/``
        a run writes with ``output.atoms_every`` (and the last chunk's ``contacts.dump``, ``bonds.dump``).
        Raises :class:`~liggchem.errors.InputError` when the run has no snapshot to analyse.

        (``liggchem.analysis`` is a layer above this reader and reads runs through it: it is reached
        through the package's lazy names, as ``lc.analyze_run``.)"""
        import liggchem

        return liggchem.analyze_run(self.path, min_contacts=min_contacts, dim=dim)

    def to_xarray(self, table: str | None = None):
        """A table of the run as an :class:`xarray.Dataset` (needs the optional dependency xarray:
        ``pip install liggchem[xarray]``): ``table`` is ``"macro"``, ``"consolidation"``,
        ``"chunks"``, ``"creep"`` or a chemistry table (default: the second stage's, :attr:`table`),
        indexed by ``step`` (``index`` for chunks, ``row`` when it has neither); every variable has a
        ``units`` attribute, the dataset the run's name, status, test, chemistry, grains and
        summary (booleans as 0/1, as netCDF stores them)."""
        try:
            import xarray
        except ImportError:
            raise ImportError("Run.to_xarray needs xarray: pip install 'liggchem[xarray]' (or pip install "
                              "xarray)") from None
        name = table or self.test.stage.table
        if name in ("macro", "consolidation", "chunks"):
            data = getattr(self, name)
        elif name in self.chemistry:
            data = self.chemistry[name]
        else:
            data = self._stage_table(name)
        index = next((c for c in ("step", "index") if c in data and data[c].is_unique), None)
        frame = data.set_index(index) if index else data.rename_axis("row")
        ds = xarray.Dataset.from_dataframe(frame)
        units = {c["name"]: c.get("unit", "") for c in self.model_columns} if name == "macro" else {}
        for var in [*ds.data_vars, *ds.coords]:
            ds[var].attrs["units"] = units.get(var) or column_unit(str(var))
        attrs = self.attrs
        ds.attrs.update({"run": self.name, "table": name, "status": self.status,
                         "test": str(attrs.get("test", self.test.name)),
                         "chemistry_model": str(attrs.get("chemistry_model", "none"))})
        if "n_grains" in attrs:
            ds.attrs["n_grains"] = int(attrs["n_grains"])
        for key, value in self.summary.items():
            if isinstance(value, (bool, int, float, str)):
                ds.attrs[f"summary_{key}"] = int(value) if isinstance(value, bool) else value
        return ds

    # -- several runs -------------------------------------------------------------------------

    @staticmethod
    def compare(runs: "Iterable[Run | str | Path] | Mapping[Any, Run | str | Path]",
                columns: Iterable[str] | None = None) -> pd.DataFrame:
        """Several runs' macro curves in one long DataFrame: a ``run`` column (the mapping's key,
        or the directory name) and the macro columns (all, or ``columns``); rows in run order.

        ``table.groupby("run")`` gives each curve back; :func:`liggchem.rundir.frame` (not exported by
        ``lc``) gives one macro column of every run side by side."""
        parts = []
        for label, run in _labelled(runs):
            table = run.macro
            if columns is not None:
                table = table[list(columns)]
            parts.append(table.assign(run=label)[["run", *table.columns]])
        if not parts:
            return pd.DataFrame({"run": pd.Series(dtype=object)})
        return pd.concat(parts, ignore_index=True)

    # -- display ------------------------------------------------------------------------------

    def __repr__(self) -> str:
        attrs = self.attrs
        words = [self.status]
        if "n_grains" in attrs:
            words.append(f"{attrs['n_grains']} grains")
        model = attrs.get("chemistry_model")
        if model and model != "none":
            words.append(f"chemistry {model}")
        words.append(self.test.stage.describe(self))
        if self._problems:
            words.append(f"{len(self._problems)} problem(s): see .problems")
        name = attrs.get("scene_name")
        head = f"'{name}' at {self._path}" if name else f"at {self._path}"
        return f"<Run {head}: {', '.join(words)}>"

    def _repr_html_(self) -> str:
        """The notebook view: status, scene, summary with units, the scene's parameters."""

        return run_html(self)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Run) and self._path.resolve() == other._path.resolve()

    def __hash__(self) -> int:
        return hash(self._path.resolve())


UNIT_SUFFIXES = (("_Pa", "Pa"), ("_m_s", "m/s"), ("_s", "s"), ("_m", "m"), ("_deg", "deg"), ("_N", "N"))
"""Column names end in their unit (``q_Pa``, ``time_mech_s``, ``v_rms_m_s``); strains, porosity, ratios
and counts have none."""


def column_unit(name: str) -> str:
    """The unit of a liggchem table column from its name's suffix (``"1"`` when it has none)."""
    for suffix, unit in UNIT_SUFFIXES:
        if name.endswith(suffix):
            return unit
    return "1"


class Summary(dict):
    """``run.summary``: the ``/summary`` numbers of a run, a plain dict with typed values.

    The keys are those results.h5 records (``peak_q_Pa``, ``eps_axial_at_peak``, ...); booleans
    stored as 0/1 (``finished``) are Python bools again. ``rows()`` gives (label, value with unit)
    pairs; the repr prints them aligned and a notebook shows them as a table."""

    def __init__(self, values: Mapping[str, Any] = ()):

        flags = {k for k, (_, kind) in SUMMARY_LABELS.items() if kind == "bool"}
        super().__init__({k: bool(v) if k in flags and v in (0, 1) else v for k, v in dict(values).items()})

    def rows(self) -> list[tuple[str, str]]:
        """(label, formatted value with unit) for every entry, the headline numbers first."""

        return summary_rows(self)

    def __repr__(self) -> str:
        if not self:
            return "<Summary: empty (the run wrote none yet)>"
        rows = self.rows()
        width = max(len(label) for label, _ in rows)
        return "\n".join(["<Summary>", *(f"  {label:<{width}}  {value}" for label, value in rows)])

    def _repr_html_(self) -> str:

        return summary_html(self)


class ChemistryTables(Mapping):
    """``run.chemistry``: the tables under ``/chemistry`` of results.h5, read on first access.

    ``run.chemistry["diagnostics"]`` (one row per chunk), ``["grains"]`` (per-grain snapshots in
    long form: one row per snapshot and grain, ``id`` = grain id), ``["bonds"]``, ``["ledger"]``
    -- whichever the model wrote (``list(run.chemistry)``); ``.attrs`` the ``/chemistry``
    attributes, ``.model`` the model name (``"none"`` without chemistry). A run without chemistry
    has no table: ``run.chemistry["diagnostics"]`` is an empty DataFrame there.
    """

    def __init__(self, run: Run):
        self._run = run
        self._cache: dict[str, pd.DataFrame] = {}

    @property
    def attrs(self) -> dict[str, Any]:
        return self._run.attrs_of("chemistry")

    @property
    def model(self) -> str:
        return str(self._run.attrs.get("chemistry_model", "unknown"))

    def _names(self) -> list[str]:
        layout = self._run._layout
        if layout is None:
            return []
        return sorted(g.split("/", 1)[1] for g in layout["groups"] if g.startswith("chemistry/") and g.count("/") == 1)

    def __getitem__(self, name: str) -> pd.DataFrame:
        """The table ``name``; an empty DataFrame for a run without chemistry (its model 'none' records
        no table); a KeyError naming the tables there are when the run's model did not record it."""
        if name not in self._cache:
            if name not in self._names() and self.model == "none":
                return pd.DataFrame()
            if name not in self._names():
                raise KeyError(f"{name!r}: this run's chemistry ({self.model}) recorded "
                               f"{', '.join(self._names()) or 'no tables'}")
            table = self._run._h5_table(f"chemistry/{name}")
            self._cache[name] = table if table is not None else pd.DataFrame()
        return self._cache[name].copy()

    def __contains__(self, name: object) -> bool:
        return name in self._names()

    def __iter__(self) -> Iterator[str]:
        return iter(self._names())

    def __len__(self) -> int:
        return len(self._names())

    def __repr__(self) -> str:
        return f"<chemistry {self.model}: tables {', '.join(self) or 'none'}; {len(self.attrs)} attributes>"


def frame(runs: "Iterable[Run | str | Path] | Mapping[Any, Run | str | Path]", column: str = "q_Pa",
          index: str = "eps_axial") -> pd.DataFrame:
    """One macro column of several runs side by side: one column per run (labelled as in
    :meth:`Run.compare`), indexed by ``index`` (``"eps_axial"``, ``"step"``, ...; the union of
    the runs' values, NaN where a run has no sample there)."""
    series = {}
    for label, run in _labelled(runs):
        table = run.macro
        series[label] = pd.Series(table[column].to_numpy(), index=pd.Index(table[index].to_numpy(), name=index))
    if not series:
        return pd.DataFrame()
    return pd.concat(series, axis=1).sort_index()


# -- helpers -----------------------------------------------------------------------------------


def _labelled(runs) -> list[tuple[Any, Run]]:
    items = runs.items() if isinstance(runs, Mapping) else ((None, r) for r in runs)
    out = []
    for label, r in items:
        run = Run.open(r)
        out.append((run.name if label is None else label, run))
    return out


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def _plain(value: Any) -> Any:
    """An HDF5 attribute as a plain Python value (str, int, float, list)."""
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value.tolist()] if value.dtype.kind in "SOU" else value.tolist()
    if isinstance(value, np.generic):
        return _plain(value.item())
    if type(value).__name__ == "Empty":  # h5py.Empty
        return None
    return value


def _plain_attrs(attrs) -> dict[str, Any]:
    return {key: _plain(attrs[key]) for key in attrs}


def _frame(columns: dict[str, np.ndarray], order: list[str] | None) -> tuple[pd.DataFrame, str]:
    """Column datasets -> DataFrame. 1-D datasets are columns; 2-D ones (row x item, e.g.
    snapshot x grain) make the table long, with ``id`` = item index + 1. Columns cut short
    by a kill in the middle of an append are cut to the shortest (and said so)."""
    note = ""
    if not columns:
        return pd.DataFrame(), note
    lengths = {name: len(v) for name, v in columns.items()}
    n = min(lengths.values())
    if len(set(lengths.values())) > 1:
        note = f"has columns of unequal length ({min(lengths.values())}-{max(lengths.values())} rows): cut to {n}"
    data = {name: _decoded(v[:n]) for name, v in columns.items()}
    wide = {name: v for name, v in data.items() if v.ndim == 2}
    if wide:
        items = {v.shape[1] for v in wide.values()}
        m = max(items)
        out = {name: np.repeat(v, m) for name, v in data.items() if v.ndim == 1}
        out["id"] = np.tile(np.arange(1, m + 1), n)
        for name, v in wide.items():
            if v.shape[1] != m:
                v = np.pad(v.astype(float), ((0, 0), (0, m - v.shape[1])), constant_values=math.nan)
            out[name] = v.reshape(-1)
        data = out
    else:
        data = {name: (v if v.ndim == 1 else list(v)) for name, v in data.items()}
    table = pd.DataFrame(data)
    first = [c for c in (order or _FIRST) if c in table]
    return table[first + [c for c in table if c not in first]], note


def _decoded(values: np.ndarray) -> np.ndarray:
    if values.dtype.kind == "S":
        return np.char.decode(values, "utf-8", "replace").astype(object)
    return values


# -- writing a run's figures ---------------------------------------------------------------------


def macro_table(run_dir: str | Path) -> pd.DataFrame:
    """The macro table of a run (:attr:`Run.macro`); for a deck run by hand it is converted from the
    engine's samples and written to ``macro.csv``, as the co-driver would."""
    return _macro_written(Run.open(run_dir))


def _macro_written(run: Run) -> pd.DataFrame:

    table = run.macro
    source = run.sources.get("macro")
    if source is None:
        raise OutputError(f"{run.path}: no macro curve ({'; '.join(run.problems)})")
    if source == SHEAR_SAMPLES:
        macro.write_macro_csv(run.path / MACRO_CSV, table, run.test.cell.layout.header)
        if table.attrs.get("peak"):
            with (run.path / MACRO_CSV).open("a") as fh:
                fh.write(macro.peak_line(table.attrs["peak"]))
        log.info("%s: wrote %s from %s", run.path, MACRO_CSV, SHEAR_SAMPLES)
    return table


def plot_run(run_dir: str | Path) -> list[Path]:
    """Draw the run's figures into run_dir/plots (:meth:`Run.plot`) and, for a macro curve, the run
    report (``report.png``, ``report.html``: :mod:`liggchem.report`); return the files written. A
    deck run by hand also gets its macro.csv (:func:`macro_table`)."""
    run = Run.open(run_dir)
    if run.test.stage.table != "macro":  # e.g. an oedometer test: its own figures (the report is a shear's)
        return run.save_plots()
    _macro_written(run)
    from liggchem.report import write_report  # matplotlib only when a report is drawn

    return [*run.save_plots(), *write_report(run)]


OVERLAY = "overlay.png"


def plot_many(run_dirs: "list[Path | str]", out: "Path | str | None" = None) -> list[Path]:
    """Overlay several runs (``liggchem plot RUN_DIR [RUN_DIR ...]``): one run draws its own plots
    and report (:func:`plot_run`); two or more draw :func:`liggchem.plots.overlay_figure` into
    ``out`` (a .png file, or a directory that gets overlay.png; default: the current directory).
    Returns the files written."""
    run_dirs = [Path(p) for p in run_dirs]
    if not run_dirs:
        raise OutputError("no run directory to plot")
    if len(run_dirs) == 1 and out is None:
        return plot_run(run_dirs[0])
    runs = [Run.open(p) for p in run_dirs]
    for run in runs:
        if run.test.stage.table == "macro":
            _macro_written(run)
    target = Path(out) if out is not None else Path.cwd() / OVERLAY
    if target.suffix.lower() != ".png":
        target = target / OVERLAY
    from liggchem.plots import overlay_figure  # matplotlib only when figures are drawn

    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        overlay_figure(runs).savefig(target)
    except OSError as exc:
        raise OutputError(f"cannot write {target}: {exc.strerror or exc}") from None
    return [target]
