"""The trapped-pressure problem of one tooth pair: cells, flow paths and constants, assembled.

``PressureModel.build(params, variant)`` runs the geometry once (profiles, cells, groove
tables) and packs what the equations in ``kernel.py`` need. ``variant='consistent'`` is the
model of docs/model.md; ``variant='paper'`` uses the paper's literal parabolas (eqs. 15-17: external
pair curvature, minima at pi/(2 z1) (1 - 2 hj/pb) and 3 pi/(2 z1)) with its fixed topology
(V1 -> outlet, V2 -> inlet, V1 - V2 through the backlash for the whole period [0, 2 pi/z1]);
its minimum volumes V10, V20 are the geometric minima of the consistent cells (the paper's
"graphical method"), and groove areas are the consistent model's.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import shapely

from igp_sim.core import kernel as K
from igp_sim.core.cell_polygons import (
    CellSections,
    GrooveTable,
    anchored_cells,
    cell_sections,
    check_cells,
)
from igp_sim.core.cells import CellSet
from igp_sim.core.geometry import GEAR_PARAMETERS, GearPair, GeometryError
from igp_sim.core.profiles import MeshProfiles
from igp_sim.parameters import (
    ATMOSPHERIC_PRESSURE,
    MODEL_PARAMETERS,
    ModelParameters,
    ParameterError,
)

VARIANTS = ('consistent', 'paper')

#: The parameters of the relief grooves: a model is re-packed for new values of these from its
#: cells' cross-sections, without generating the gears again.
GROOVE_PARAMETERS = ('groove_outlet_edge', 'groove_inlet_edge', 'groove_sides')

#: Absolute pressure floor with free air (vapour/cavitation), Pa.
CAVITATION_FLOOR = 2000.0


@dataclasses.dataclass(frozen=True)
class PressureModel:
    """Everything the pressure equations of one tooth pair need; immutable once built."""

    params: ModelParameters
    variant: str
    geometry: GearPair
    profiles: MeshProfiles
    cells: CellSet
    grooves: GrooveTable
    constants: np.ndarray
    tables: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
    sections: CellSections

    @classmethod
    def build(cls, params: ModelParameters, variant: str = 'consistent',
              groove_points: int = 401) -> PressureModel:
        """Generate the pair and pack the model of ``variant`` ('consistent' or 'paper')."""
        if variant not in VARIANTS:
            raise ValueError(f'variant {variant!r} is not one of {", ".join(VARIANTS)}')
        g, profiles, cells, sections = _generate(params, groove_points)
        grooves = sections.groove_table(params.groove_outlet_edge, params.groove_inlet_edge,
                                        params.groove_sides)
        return cls._pack(params, variant, g, profiles, cells, grooves, sections)

    def with_parameters(self, params: ModelParameters) -> PressureModel:
        """A model for ``params``, reusing this one's geometry when only ``live`` parameters
        (fluid, leakage, ports, speed) or the relief grooves (edges, sides) changed, else
        generated anew.
        """
        same_geometry = all(getattr(params, row.name) == getattr(self.params, row.name)
                            for row in MODEL_PARAMETERS
                            if not row.live and row.name not in GROOVE_PARAMETERS)
        if not same_geometry:
            return self.build(params, self.variant, len(self.tables[0]))
        grooves = self.grooves
        if any(getattr(params, n) != getattr(self.params, n) for n in GROOVE_PARAMETERS):
            grooves = self.sections.groove_table(params.groove_outlet_edge,
                                                 params.groove_inlet_edge, params.groove_sides)
        return self._pack(params, self.variant, self.geometry, self.profiles, self.cells,
                          grooves, self.sections)

    def with_groove_table(self, params: ModelParameters, grooves: GrooveTable
                          ) -> PressureModel:
        """The model of ``params`` on this model's geometry, with these groove flow-area
        tables (``CellSections.groove_table`` of ``self.sections``, or any table on the same
        life grids). ``params`` may differ from this model's only in live and groove
        parameters (``ValueError`` otherwise, and for a table on other grids).
        """
        changed = [row.name for row in MODEL_PARAMETERS
                   if not row.live and row.name not in GROOVE_PARAMETERS
                   and getattr(params, row.name) != getattr(self.params, row.name)]
        if changed:
            raise ValueError(f'with_groove_table keeps the geometry, but {", ".join(changed)} '
                             'changed: build the model anew (PressureModel.build)')
        for name in ('V1', 'V2'):
            grid = self.sections.phi[name]
            if not (np.array_equal(grooves.phi[name], grid)
                    and len(grooves.outlet[name]) == len(grid)
                    and len(grooves.inlet[name]) == len(grid)):
                raise ValueError(f'groove table of {name} is not on the life grid of the '
                                 f'cells\' sections ({len(grid)} angles)')
        return self._pack(params, self.variant, self.geometry, self.profiles, self.cells,
                          grooves, self.sections)

    def with_grooves(self, outlet_edge: float, inlet_edge: float, sides: int) -> PressureModel:
        """The model with other relief grooves: edges in m (negative = no groove), ``sides``
        1 or 2. Reuses the geometry and the cells' cross-sections (a few ms); the values are
        checked against the parameter table (``ParameterError`` if out of range).
        """
        return self.with_parameters(self.params.replace(
            groove_outlet_edge=outlet_edge, groove_inlet_edge=inlet_edge, groove_sides=sides))

    @classmethod
    def _pack(cls, params: ModelParameters, variant: str, g: GearPair, profiles: MeshProfiles,
              cells: CellSet, grooves: GrooveTable, sections: CellSections) -> PressureModel:
        c = np.zeros(K.C_SIZE)
        c[K.C_FACE_WIDTH] = params.face_width
        c[K.C_BULK_MODULUS] = params.bulk_modulus
        c[K.C_AIR_FRACTION] = params.air_fraction
        c[K.C_POLYTROPIC] = params.polytropic_index
        c[K.C_FLOW_COEFF] = params.discharge_coeff * math.sqrt(2.0 / params.density)
        c[K.C_TRANSITION] = params.transition_pressure
        c[K.C_BACKLASH_AREA] = params.backlash * params.face_width
        c[K.C_LEAK_OUTLET] = params.leak_area_outlet
        c[K.C_LEAK_INLET] = params.leak_area_inlet
        c[K.C_P_ATM] = ATMOSPHERIC_PRESSURE
        c[K.C_P_FLOOR] = CAVITATION_FLOOR
        k = g.speed_ratio
        c[K.C_CONTACT_FIRST] = g.contact_limits_drive()[0]
        c[K.C_BASE_RADIUS] = g.base_radius_pinion
        c[K.C_BASE_PITCH] = g.base_pitch
        c[K.C_FLOW0] = 0.5 * (g.tip_radius_pinion**2 - g.working_radius_pinion**2
                              + k * (g.working_radius_ring**2 - g.tip_radius_ring**2))
        c[K.C_FLOW2] = 0.5 * (1.0 - k)
        if variant == 'consistent':
            c[K.C_VARIANT] = K.VARIANT_CONSISTENT
            lives = [(cells[n].birth, cells[n].death) for n in ('V1', 'V2')]
            coeffs = [_padded(cells[n].area.coef) for n in ('V1', 'V2')]
        else:
            c[K.C_VARIANT] = K.VARIANT_PAPER
            lives, coeffs = _paper_cells(g, cells)
        for (birth, death), base_life in zip(lives, (K.C_BIRTH1, K.C_BIRTH2)):
            c[base_life], c[base_life + 1] = birth, death
        c[K.C_A1:K.C_A1 + 3] = coeffs[0]
        c[K.C_A2:K.C_A2 + 3] = coeffs[1]
        for name, base in (('V1', K.C_GROOVE1), ('V2', K.C_GROOVE2)):
            grid = grooves.phi[name]
            c[base], c[base + 1] = grid[0], grid[1] - grid[0]
        tables = tuple(np.ascontiguousarray(t, dtype=np.float64) for t in (
            grooves.outlet['V1'], grooves.inlet['V1'], grooves.outlet['V2'],
            grooves.inlet['V2']))
        return cls(params, variant, g, profiles, cells, grooves, c, tables, sections)

    # --- lives and volumes ---------------------------------------------------------------------
    @property
    def life1(self) -> tuple[float, float]:
        """(birth, death) of V1 in this variant, rad."""
        return float(self.constants[K.C_BIRTH1]), float(self.constants[K.C_DEATH1])

    @property
    def life2(self) -> tuple[float, float]:
        """(birth, death) of V2 in this variant, rad."""
        return float(self.constants[K.C_BIRTH2]), float(self.constants[K.C_DEATH2])

    @property
    def span(self) -> tuple[float, float]:
        """First birth and last death of the pair's cells, rad."""
        return (min(self.life1[0], self.life2[0]), max(self.life1[1], self.life2[1]))

    @property
    def events(self) -> tuple[float, ...]:
        """Sorted angles where a cell is born or dies (the topology switches there), rad."""
        return tuple(sorted({*self.life1, *self.life2}))

    def alive(self, phi: float) -> tuple[bool, bool]:
        """Whether V1 and V2 exist at phi."""
        (b1, d1), (b2, d2) = self.life1, self.life2
        return (b1 <= phi <= d1), (b2 <= phi <= d2)

    def volumes(self, phi: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """V1, V2 and V (m^3) at phi; NaN where the cell does not exist."""
        phi = np.asarray(phi, dtype=float)
        c = self.constants
        out = []
        for base, (birth, death) in ((K.C_A1, self.life1), (K.C_A2, self.life2)):
            area = c[base] + phi * (c[base + 1] + phi * c[base + 2])
            out.append(np.where((phi >= birth) & (phi <= death), area * c[K.C_FACE_WIDTH],
                                np.nan))
        both = np.where(np.isnan(out[0]) | np.isnan(out[1]), np.nan, out[0] + out[1])
        return out[0], out[1], both

    def rates(self, phi: float, p1: float, p2: float, omega: float, p_in: float,
              p_out: float) -> tuple[np.ndarray, np.ndarray]:
        """(dp/dt as a 2-vector in Pa/s, 2x2 Jacobian in 1/s) at phi."""
        alive1, alive2 = self.alive(phi)
        f1, f2, j11, j12, j21, j22 = K.pressure_rates(
            self.constants, phi, p1, p2, omega, p_in, p_out, alive1, alive2, *self.tables)
        return np.array([f1, f2]), np.array([[j11, j12], [j21, j22]])


def _generate(params: ModelParameters, groove_points: int
              ) -> tuple[GearPair, MeshProfiles, CellSet, CellSections]:
    """Pair, profiles, cells and their sections, checked (``check_cells``); any failure of
    the generation becomes a ``GeometryError`` naming the gear parameters.
    """
    try:
        g = GearPair.from_parameters(params)
        profiles = MeshProfiles.generate(g)
        cells, geo = anchored_cells(profiles)
        sections = cell_sections(g, cells, geo, groove_points)
        check_cells(g, cells, sections)
    except ParameterError:
        raise
    except (ValueError, ArithmeticError, IndexError, shapely.errors.GEOSException) as exc:
        raise GeometryError(params, GEAR_PARAMETERS,
                            f'this gear pair cannot be generated ({exc})') from exc
    return g, profiles, cells, sections


def _padded(coef: np.ndarray) -> np.ndarray:
    out = np.zeros(3)
    out[:len(coef)] = coef
    return out


def _paper_cells(g: GearPair, cells: CellSet
                 ) -> tuple[list[tuple[float, float]], list[np.ndarray]]:
    """The paper's eqs. 16-17 as area parabolas over [0, 2 pi/z1] (per unit face width)."""
    z = g.params.teeth_pinion
    rb, pb, hj = g.base_radius_pinion, g.base_pitch, g.params.backlash
    shrink = 1 - 2 * hj / pb
    v10 = cells['V1'].min_in_life()[1]
    v20 = cells['V2'].min_in_life()[1]
    k1, phi1 = math.pi / z * shrink * rb**2, math.pi / (2 * z) * shrink
    k2, phi2 = math.pi / z * rb**2, 3 * math.pi / (2 * z)
    coeffs = [np.array([v10 + k1 * phi1**2, -2 * k1 * phi1, k1]),
              np.array([v20 + k2 * phi2**2, -2 * k2 * phi2, k2])]
    period = 2 * math.pi / z
    return [(0.0, period), (0.0, period)], coeffs
