"""Shared helpers of the service tests, now in :mod:`companion.testing.processes`
(the benchmarks use them too); re-exported here for the test modules."""

from companion.testing.processes import (
    REPO, free_port, free_ports, env, write_config, start_service, start_fake_autopilot, start_zenoh_watch, wait_tcp, wait_udp_bound, stop, Client,
)

__all__ = ["REPO", "free_port", "free_ports", "env", "write_config", "start_service",
           "start_fake_autopilot", "start_zenoh_watch", "wait_tcp", "wait_udp_bound", "stop", "Client"]
