"""Colorimetry: the spectral grid, tristimulus values, CIELAB and ΔE, tolerance classes,
display colours, datasets and reference sources.
"""
