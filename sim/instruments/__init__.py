"""Models of the rig's instruments: the channels, the channel model, the LED luminaire, the
colour meter and the spectroradiometer.
"""
