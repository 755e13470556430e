"""Support for the tests and benchmarks (processes, MAVLink frame builders); not used at run time."""
