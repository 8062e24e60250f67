"""The bench instrument, no ROS: transducer model (``transducer``), fault injection
(``faults``), counter-based noise (``noise``) and the class that composes them over a
stream's samples (``instrument.Instrument``).
"""

from igp_sim.instrument.fault_events import FaultEvent
from igp_sim.instrument.faults import Fault, parse_faults
from igp_sim.instrument.instrument import Instrument
from igp_sim.instrument.transducer import Transducer, TransducerSettings

__all__ = ['Fault', 'FaultEvent', 'Instrument', 'Transducer', 'TransducerSettings', 'parse_faults']
