"""The paper's three simulation cases and the numbers it reports (Guo & Guan 2021, section 4).

Cases (docs/model.md section 7): inlet 0, outlet 10 MPa; (i) no backlash, no groove; (ii) backlash
0.06 mm ("0.06 m" in the paper is a typo), no groove; (iii) backlash 0.06 mm and grooves with
edges at 0.5 pi m. Face width, speed, bulk modulus and density are not given in the paper: the
table defaults apply. The paper's oil has a constant bulk modulus, so every case sets
``air_fraction = 0`` explicitly (the table's default has free air and a cavitation floor).
"""

from __future__ import annotations

from typing import Any

NO_GROOVES = {'groove_outlet_edge': -1.0, 'groove_inlet_edge': -1.0}
#: The paper's oil model: constant bulk modulus, no free air (negative absolute pressure allowed).
CONSTANT_BETA = {'air_fraction': 0.0}

PAPER_CASES: dict[str, dict[str, Any]] = {
    'i': {'backlash': 0.0, **NO_GROOVES, **CONSTANT_BETA},
    'ii': {'backlash': 6e-5, **NO_GROOVES, **CONSTANT_BETA},
    'iii': {'backlash': 6e-5, **CONSTANT_BETA},
}

#: What the paper reports: cell minima (value as printed, "mm^3"; angle rad) and pressure peaks
#: (MPa; the paper gives their angles as 0.12 and 0.36 rad in every case).
PAPER_CELLS = {'V1': (2.34, 0.12), 'V2': (2.12, 0.36)}
PAPER_PEAKS = {'i': (35.5, 40.2), 'ii': (30.2, 20.24), 'iii': (16.5, 18.2)}
PAPER_PEAK_ANGLES = (0.12, 0.36)
#: Geometry the paper states: base pitch (mm) and total tooth heights (mm).
PAPER_GEOMETRY = {'base_pitch': 8.856, 'tooth_height_pinion': 6.734,
                  'tooth_height_ring': 6.766}
