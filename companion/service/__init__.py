"""The live companion service: MAVLink in and out, the Zenoh feed, systemd glue.

Entry points (see docs/service.md): ``companion run`` (:mod:`.cli`),
:func:`companion.service.runtime.run_service` and
:func:`companion.service.realtime.run_realtime_replay`. Importing this package is
cheap (the config sections live in :mod:`.config`); the heavy modules import
pymavlink and Zenoh on use.
"""
