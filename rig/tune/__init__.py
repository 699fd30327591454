"""``rig tune``: the luminaire set to a target colour and illuminance with the meter in the
loop (docs/tune.md). The request (:mod:`rig.tune.request`), the model it predicts with
(:mod:`rig.tune.model`), the closed loop (:mod:`rig.tune.loop`), a tune end to end and its
resume (:mod:`rig.tune.session`); the numerics are :mod:`sim.instruments.tuning`."""
