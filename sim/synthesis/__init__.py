"""Images and sensor readings of the characterised luminaires' patterns, from a solved transport.

The renderer (:mod:`sim.render`) solves a transport per emission component once; what a
pattern or a setting of many fixtures looks like then is instrument logic, a weighted sum
of its coefficients under the characterised channels' spectra, and lives here:

- :mod:`sim.synthesis.channels`: :class:`~sim.synthesis.channels.ChannelSynthesis` (one
  pattern everywhere) and :class:`~sim.synthesis.channels.FixtureSynthesis` (each fixture at
  its own levels);
- :mod:`sim.synthesis.fragments`: a setting's image straight from the fragments'
  coefficients, whatever the number of fixtures.
"""
