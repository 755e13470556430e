"""companion: analytical-redundancy virtual sensors, independent AHRS and sensor health
for a MAVLink companion computer. The estimation core (``companion.core``) is pure;
``mavlink_bridge`` does all MAVLink I/O."""

__version__ = "0.1.0"
