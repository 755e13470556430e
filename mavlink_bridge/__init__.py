"""All MAVLink I/O: decoding messages into typed samples, reading logs, writing logs,
and the live link. Nothing in ``companion``'s estimation core imports pymavlink."""
