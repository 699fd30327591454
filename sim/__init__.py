"""Spectral simulation: spectra, colorimetry, the luminaire channel model.

Pure computation on arrays. Wavelengths are on the last axis; no device,
database or CLI is imported here (see ``shared/design.md``).
"""
