"""Spectral simulation: pure computation on arrays, in sub-packages by job.

- :mod:`sim.colour`: the spectral grid, tables joined onto it, tristimulus values,
  CIELAB and ΔE, tolerance classes, colour quality (Ra, Rf, CCT, Duv), display colours,
  datasets and reference sources;
- :mod:`sim.instruments`: the luminaire's channels and channel model, the LED luminaire,
  the colour meter and spectroradiometer models, levels for a target colour;
- :mod:`sim.camera`: a camera's sensor model and the comparison of a render with a
  photograph;
- :mod:`sim.photometry`: photometric files (IES, LDT) to intensity tables;
- :mod:`sim.render`: the spectral renderer.

Wavelengths are on the last axis; no device, database or CLI is imported here
(docs/architecture.md, enforced by tests/architecture).
"""
