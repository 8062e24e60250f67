"""Groove flow areas for any groove edges from one geometry's cell polygons, and the model cache.

Generating a gear pair and its cells costs ~0.5 s, nearly all of it the cell polygons on the
groove-table grid; the groove edges only clip those polygons. ``CellPolygons`` keeps the
polygons of V1 and V2 on that grid and clips them for any pair of edges at once (the
half-plane area of ``cell_polygons.half_plane_area`` over every polygon from prefix sums,
``_Clipper``), so a new groove design costs about a millisecond. ``ModelCache`` keeps the
models (and in clip mode the polygons) per gear geometry.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any

import numpy as np

from igp_sim.core import cell_polygons as CP
from igp_sim.core.pressure import PressureModel
from igp_sim.parameters import MODEL_PARAMETERS, ModelParameters

__all__ = ['CellPolygons', 'ModelCache', 'GROOVE_NAMES', 'geometry_key']

#: Parameters that only shape the groove tables (not the gears or the cells).
GROOVE_NAMES = ('groove_outlet_edge', 'groove_inlet_edge', 'groove_sides')
_GEOMETRY_NAMES = tuple(row.name for row in MODEL_PARAMETERS
                        if not row.live and row.name not in GROOVE_NAMES)


def geometry_key(params: ModelParameters | dict[str, Any]) -> tuple:
    """What identifies a gear geometry and its cells: the non-live, non-groove parameters."""
    get = params.get if isinstance(params, dict) else lambda n: getattr(params, n)
    return tuple(get(name) for name in _GEOMETRY_NAMES)


#: Segments longer than this (m, in x) are clipped one by one (the straight cuts at the cell
#: ends); the short outline segments near an edge are found in a window of the x-sorted list.
_LONG_SEGMENT = 2e-4


class _Clipper:
    """Half-plane areas of many closed counter-clockwise polygons at any edge.

    The area of a polygon where u >= e (u = x for an outlet groove, -x for an inlet one) is
    the integral of max(u - e, 0) dv around it (``cell_polygons.half_plane_area``): segments
    wholly at u >= e add 0.5 (u0 + u1) dv - e dv (prefix sums per polygon over the segments
    sorted by their smaller u: one binary search per polygon), the few that cross u = e add
    their part exactly. Equal to ``half_plane_area`` to rounding; cost O(polygons log n).
    """

    def __init__(self, polygons: list[np.ndarray], side: int) -> None:
        lengths = np.array([len(p) for p in polygons])
        starts = np.concatenate(([0], np.cumsum(lengths)))
        xy = np.vstack(polygons)
        nxt = np.arange(1, len(xy) + 1)
        nxt[starts[1:] - 1] = starts[:-1]
        u0 = side * xy[:, 0]
        u1 = u0[nxt]
        dv = side * (xy[nxt, 1] - xy[:, 1])
        pid = np.repeat(np.arange(len(polygons)), lengths)
        low = np.minimum(u0, u1)
        self.count = len(polygons)
        # wholly inside: per-polygon prefix sums in order of the smaller u
        span = float(np.abs(u0).max()) * 4.0 + 1.0
        self._offset = np.arange(self.count) * span
        order = np.lexsort((low, pid))
        self._keys = (pid * span + low)[order]
        self._sum_uv = np.concatenate(([0.0], np.cumsum((0.5 * (u0 + u1) * dv)[order])))
        self._sum_v = np.concatenate(([0.0], np.cumsum(dv[order])))
        self._ends = starts[1:]
        # crossing: short segments by their smaller u, long ones apart
        long = np.abs(u1 - u0) > _LONG_SEGMENT
        short = np.flatnonzero(~long)
        by_low = short[np.argsort(low[short])]
        self._short = (low[by_low], u0[by_low], u1[by_low], dv[by_low], pid[by_low])
        far = np.flatnonzero(long)
        self._long = (u0[far], u1[far], dv[far], pid[far])

    def areas(self, edge: float) -> np.ndarray:
        """Area of each polygon where u >= edge, m^2."""
        at = np.searchsorted(self._keys, self._offset + edge, side='left')
        inside = (self._sum_uv[self._ends] - self._sum_uv[at]) \
            - edge * (self._sum_v[self._ends] - self._sum_v[at])
        low, u0, u1, dv, pid = self._short
        a = np.searchsorted(low, edge - _LONG_SEGMENT, side='left')
        b = np.searchsorted(low, edge, side='left')
        parts = [self._crossing(u0[a:b], u1[a:b], dv[a:b], pid[a:b], edge),
                 self._crossing(*self._long, edge)]
        return inside + parts[0] + parts[1]

    def _crossing(self, u0: np.ndarray, u1: np.ndarray, dv: np.ndarray, pid: np.ndarray,
                  edge: float) -> np.ndarray:
        g0, g1 = u0 - edge, u1 - edge
        cross = ((g0 > 0) & (g1 < 0)) | ((g0 < 0) & (g1 > 0))
        g0, g1, dv, pid = g0[cross], g1[cross], dv[cross], pid[cross]
        gpos = np.where(g0 > 0, g0, g1)
        part = 0.5 * gpos**2 / (np.abs(g0) + np.abs(g1)) * dv
        return np.bincount(pid, weights=part, minlength=self.count)


class CellPolygons:
    """The cross-section polygons of V1 and V2 on the groove-table grid of ``model``."""

    def __init__(self, model: PressureModel) -> None:
        self.model = model
        g, profiles, cells = model.geometry, model.profiles, model.cells
        geo = CP.CellGeometry(profiles)
        pinion = CP._Window(profiles.pinion)
        ring = CP._Window(profiles.ring, np.array(g.ring_center))
        self.phi: dict[str, np.ndarray] = {}
        self._clippers: dict[str, tuple[_Clipper, _Clipper]] = {}
        for name in ('V1', 'V2'):
            cell = cells[name]
            grid = model.grooves.phi[name]
            polygons = []
            for phi in grid:
                phi = float(phi)
                pin = pinion.place(profiles.pinion.flank_theta_at_working_radius + phi)
                rng = ring.place(-profiles.ring.flank_theta_at_working_radius
                                 + phi * g.speed_ratio)
                try:  # as cell_polygons.groove_table cuts them
                    poly = np.vstack([
                        pin.chain(geo, cell.outlet_end.pinion, cell.inlet_end.pinion, phi),
                        rng.chain(geo, cell.outlet_end.ring, cell.inlet_end.ring, phi)[::-1]])
                except CP._OutsideWindow:
                    poly = geo.polygon(cell.inlet_end, cell.outlet_end, phi)
                if CP.shoelace(poly) < 0:
                    poly = poly[::-1]
                polygons.append(poly)
            self.phi[name] = grid
            self._clippers[name] = (_Clipper(polygons, +1), _Clipper(polygons, -1))

    def groove_table(self, outlet_edge: float, inlet_edge: float, sides: int
                     ) -> CP.GrooveTable:
        """The groove flow areas (m^2) of V1 and V2 for these edges (negative = no groove)
        and number of grooved sides, on the model's grid: ``cell_polygons.groove_table``'s.
        """
        outs, ins = {}, {}
        for name, (outlet, inlet) in self._clippers.items():
            n = len(self.phi[name])
            out = outlet.areas(outlet_edge) if outlet_edge >= 0 else np.zeros(n)
            inl = inlet.areas(inlet_edge) if inlet_edge >= 0 else np.zeros(n)
            outs[name] = out * sides
            ins[name] = inl * sides
        return CP.GrooveTable(dict(self.phi), outs, ins)

    def model_for(self, params: ModelParameters) -> PressureModel:
        """``PressureModel`` of ``params`` (same geometry as this one's, any grooves and live
        parameters): the geometry reused, the groove tables clipped anew.
        """
        base = self.model
        table = self.groove_table(params.groove_outlet_edge, params.groove_inlet_edge,
                                  params.groove_sides)
        return PressureModel._pack(params, base.variant, base.geometry, base.profiles,
                                   base.cells, table)


class ModelCache:
    """``PressureModel`` per design point, reusing what the points share (LRU per geometry).

    ``clip=False``: a model per geometry and grooves (``PressureModel.build``), others with the
    same geometry and grooves by ``with_parameters`` (live parameters only). ``clip=True`` (a
    study that varies the grooves): per geometry the cells' polygons once (``CellPolygons``),
    every groove design clipped from them. Either way a point's model depends only on the
    point and the mode, not on which points came before it (so any worker gives the same row).
    ``stats`` counts each kind of reuse.
    """

    def __init__(self, variant: str = 'consistent', clip: bool = False, size: int = 8
                 ) -> None:
        self.variant = variant
        self.clip = clip
        self.size = size
        self._entries: OrderedDict[tuple, dict[str, Any]] = OrderedDict()
        self.stats = {'built': 0, 'clipped': 0, 'reused': 0}

    def model(self, params: ModelParameters) -> PressureModel:
        """The model of ``params`` (``PressureModel.build`` raises for a bad geometry)."""
        key = geometry_key(params)
        entry = self._entries.get(key)
        if entry is None:
            entry = {'models': {}, 'polygons': None}
            if self.clip:  # the cells without grooves, then their polygons
                bare = params.replace(groove_outlet_edge=-1.0, groove_inlet_edge=-1.0)
                entry['polygons'] = CellPolygons(PressureModel.build(bare, self.variant))
            self._entries[key] = entry
            while len(self._entries) > self.size:
                self._entries.popitem(last=False)
        self._entries.move_to_end(key)
        grooves = tuple(getattr(params, n) for n in GROOVE_NAMES)
        models: dict[tuple, PressureModel] = entry['models']
        known = models.get(grooves)
        if known is not None:
            self.stats['reused'] += 1
            return known.with_parameters(params)
        if self.clip:
            model = entry['polygons'].model_for(params)
            self.stats['clipped'] += 1
        else:
            model = PressureModel.build(params, self.variant)
            self.stats['built'] += 1
        if len(models) >= 64:
            models.pop(next(iter(models)))
        models[grooves] = model
        return model
