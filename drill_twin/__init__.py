"""drill_twin: a ROS 2 digital twin of drill-string torsional vibration (stick-slip).

The numerical core (:mod:`drill_twin.core`) and the I/O layer (:mod:`drill_twin.io`)
import no ROS; the nodes live in :mod:`drill_twin.ros`.
"""

__version__ = "0.1.0"
