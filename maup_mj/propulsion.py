"""The vehicle's propulsion unit for ``rotor_model="bemt"``: propeller table, motor, packing.

One :class:`Propulsion` holds what the compiled slot loop needs to fly the blade-element
rotor on its motor: the rotor coefficient table of the propeller
(:mod:`maup_mj.rotor_table`), the packed motor + ESC constants (:mod:`maup_mj.motor`) and the
static hover point. Building the
table solves the blade-element model on a 101 x 113 grid (tens of seconds), so tables are
cached in memory and on disk (``$MAUP_MJ_CACHE`` or ``~/.cache/maup-mj``), keyed by a hash of
the propeller file, the grid and the solver version; the disk copy is written to a temporary
file and renamed, so an interrupted build never leaves a corrupt cache.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import inspect
import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from maup_mj import bemt, induced_velocity
from maup_mj import propeller as propeller_module
from maup_mj import rotor_table as table_module
from maup_mj.bemt import TableGrid
from maup_mj.motor import MotorConstants, MotorParams, load_motor_params, pack_motor_params
from maup_mj.propeller import DEFAULT_PROPELLER_FILE, load_propeller
from maup_mj.rotor_table import RotorTable, build_rotor_table

_TABLE_ARRAYS = ("ct", "cq", "ch")

_TABLE_SOURCES = (bemt, induced_velocity, propeller_module, table_module)
"""Modules whose source is part of the table cache key: any solver change rebuilds the table."""


def cache_dir() -> Path:
    """Folder of the rotor-table cache (``$MAUP_MJ_CACHE`` or ``~/.cache/maup-mj``)."""
    root = os.environ.get("MAUP_MJ_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "maup-mj"


def _table_key(propeller_file: Path) -> str:
    digest = hashlib.sha256()
    digest.update(propeller_file.read_bytes())
    for module in _TABLE_SOURCES:
        digest.update(inspect.getsource(module).encode())
    return digest.hexdigest()[:16]


@functools.cache
def rotor_table(propeller_file: Path = DEFAULT_PROPELLER_FILE) -> RotorTable:
    """The default-grid rotor table of a propeller file, built once and cached on disk."""
    propeller = load_propeller(propeller_file)
    path = cache_dir() / f"rotor_table_{_table_key(Path(propeller_file))}.npz"
    if path.exists():
        try:
            with np.load(path) as stored:
                meta = json.loads(str(stored["meta"]))
                arrays = {name: np.ascontiguousarray(stored[name]) for name in _TABLE_ARRAYS}
            return RotorTable(**arrays, **meta)
        except (OSError, KeyError, ValueError, TypeError):
            pass  # unreadable or outdated cache: rebuild it below
    table = build_rotor_table(propeller)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {
        f.name: getattr(table, f.name)
        for f in dataclasses.fields(table)
        if f.name not in _TABLE_ARRAYS and f.name != "interpolation_error"
    }
    handle, temporary = tempfile.mkstemp(dir=path.parent, suffix=".npz.tmp")
    try:
        with os.fdopen(handle, "wb") as stream:
            np.savez(stream, meta=json.dumps(meta), **{n: getattr(table, n) for n in _TABLE_ARRAYS})
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.unlink(temporary)
    return table


@dataclass(frozen=True)
class Propulsion:
    """Propeller table and motor of every rotor of the vehicle.

    Attributes:
        table: Rotor coefficient table of the propeller.
        motor: Motor + ESC + battery constants.
        air_density_kgpm3: Air density of the flight [kg/m^3].
        hover_thrust_n: Per-rotor thrust in hover m g / 4 [N].
    """

    table: RotorTable
    motor: MotorParams
    air_density_kgpm3: float
    hover_thrust_n: float

    @classmethod
    def default(cls, air_density_kgpm3: float, hover_thrust_n: float) -> Propulsion:
        """The vehicle's propeller (:data:`maup_mj.propeller.DEFAULT_PROPELLER_FILE`) and motor."""
        return cls(rotor_table(), load_motor_params(), air_density_kgpm3, hover_thrust_n)

    @property
    def static_ct(self) -> float:
        """C_T of the table at zero inflow [-]."""
        thrust, _, _ = self.table.loads(1.0, 0.0, 0.0, self.air_density_kgpm3)
        radius = self.table.radius_m
        return thrust / (self.air_density_kgpm3 * np.pi * radius**4)

    @property
    def hover_torque_per_thrust_m(self) -> float:
        """Shaft torque per newton of thrust at zero inflow, Q / T = R C_Q / C_T [m]: the
        propeller's yaw moment k_m (independent of the speed, as the table assumes)."""
        thrust, torque, _ = self.table.loads(1.0, 0.0, 0.0, self.air_density_kgpm3)
        return float(torque / thrust)

    @property
    def hover_speed_radps(self) -> float:
        """Rotor speed giving the hover thrust in still air [rad/s] (from the table)."""
        radius = self.table.radius_m
        return float(
            np.sqrt(
                self.hover_thrust_n / (self.air_density_kgpm3 * np.pi * radius**4 * self.static_ct)
            )
        )

    @property
    def hover_tip_speed_mps(self) -> float:
        """Blade tip speed Omega_h R at the hover rotor speed [m/s]."""
        return self.hover_speed_radps * self.table.radius_m

    def grid(self) -> TableGrid:
        """The table's grid and air constants for :func:`maup_mj.compiled.fused_slot_kernel`."""
        table = self.table
        return TableGrid(
            mu_z_min=float(table.mu_z_min),
            mu_z_step=float(table.mu_z_step),
            mu_x_min=float(table.mu_x_min),
            mu_x_step=float(table.mu_x_step),
            air_density=float(self.air_density_kgpm3),
            radius=float(table.radius_m),
            hover_ct=float(self.static_ct),
        )

    def motor_constants(self) -> MotorConstants:
        """The motor's kernel constants (:func:`maup_mj.motor.pack_motor_params`)."""
        return pack_motor_params(self.motor)

    def describe(self) -> dict[str, object]:
        """Propeller, motor and hover point for reports (JSON-ready)."""
        return {
            "propeller": self.table.propeller_name,
            "radius_m": self.table.radius_m,
            "motor": json.loads(json.dumps(self.motor.__dict__, default=str)),
            "hover_speed_radps": self.hover_speed_radps,
        }
