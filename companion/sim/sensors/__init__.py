"""Sensor models sampled from a :class:`~companion.sim.flight.TruthTrace`.

Each model is a function ``(trace, idx, params, rng, ...) -> dict of arrays`` in SI
units, vectorised over the sample indices ``idx`` (integration steps). Anything
with memory (lags, Gauss-Markov biases) is run with ``scipy.signal.lfilter`` so
a 10-minute flight costs milliseconds; every model draws from its own seeded
``numpy.random.Generator``, so a seed reproduces the flight bit for bit.
"""
