"""The camera: its sensor model (sensitivities, noise, development) and the comparison of a
render with a photograph.
"""
