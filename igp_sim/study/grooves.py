"""Models of many design points that share a gear geometry, and their groove tables.

Generating a gear pair and its cells costs about 0.2 s; the groove edges only clip the
cells' cross-sections, which every ``PressureModel`` carries (``model.sections``,
``cell_polygons.CellSections``). ``ModelCache`` keeps one model per gear geometry and derives
the others from it: live parameters by ``with_parameters``, grooves (``clip`` mode) by
clipping the sections (``groove_table``, a few milliseconds).
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any

from igp_sim.core.cell_polygons import CellSections, GrooveTable
from igp_sim.core.pressure import GROOVE_PARAMETERS, PressureModel
from igp_sim.parameters import MODEL_PARAMETERS, ModelParameters

__all__ = ['ModelCache', 'GROOVE_NAMES', 'geometry_key', 'groove_table']

#: Parameters that only shape the groove tables (not the gears or the cells).
GROOVE_NAMES = GROOVE_PARAMETERS
_GEOMETRY_NAMES = tuple(row.name for row in MODEL_PARAMETERS
                        if not row.live and row.name not in GROOVE_NAMES)


def geometry_key(params: ModelParameters | dict[str, Any]) -> tuple:
    """What identifies a gear geometry and its cells: the non-live, non-groove parameters."""
    get = params.get if isinstance(params, dict) else lambda n: getattr(params, n)
    return tuple(get(name) for name in _GEOMETRY_NAMES)


def groove_table(sections: CellSections, outlet_edge: float, inlet_edge: float, sides: int
                 ) -> GrooveTable:
    """Groove flow areas (m^2) of V1 and V2 on the sections' grids for these edges (m,
    negative = no groove) and grooved sides: ``CellSections.groove_table`` by its monotone
    runs (``method='runs'``: ~1 ms a design, and the same numbers for an edge whichever other
    designs a worker clipped before).
    """
    return sections.groove_table(outlet_edge, inlet_edge, sides, method='runs')


def _with_grooves(base: PressureModel, params: ModelParameters) -> PressureModel:
    """The model of ``params`` on ``base``'s geometry, its groove tables from ``groove_table``
    (``PressureModel.with_groove_table``).
    """
    return base.with_groove_table(params, groove_table(
        base.sections, params.groove_outlet_edge, params.groove_inlet_edge,
        params.groove_sides))


class ModelCache:
    """``PressureModel`` per design point, reusing what the points share (LRU per geometry).

    ``clip=False``: a model per geometry and grooves (``PressureModel.build``), others with the
    same geometry and grooves by ``with_parameters`` (live parameters only). ``clip=True`` (a
    study that varies the grooves): the geometry built once, every groove design's tables by
    ``groove_table`` (also the first one's). Either way a point's model depends only on the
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
            entry = {'models': {}, 'base': None}
            if self.clip:
                entry['base'] = PressureModel.build(params, self.variant)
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
            model = _with_grooves(entry['base'], params)
            self.stats['clipped'] += 1
        else:
            model = PressureModel.build(params, self.variant)
            self.stats['built'] += 1
        if len(models) >= 64:
            models.pop(next(iter(models)))
        models[grooves] = model
        return model
