"""Fleet health dashboard: the services' Zenoh health feeds as one live table.

``model`` (pure: payloads in, fleet state out), ``render`` (rich table), ``feed``
(Zenoh subscription), ``cli`` (``companion dashboard``).
"""
