"""ROS-free core of rehab_ui: plain values in, plain values out; no clocks, no I/O.

- :mod:`.decimate`: the page update rate and which samples reach the pages.
- :mod:`.commands`: the console's commands, their arguments, who may send them and when.
- :mod:`.ratelimit`: token buckets per client.
- :mod:`.auth`: the station secret, the Host and Origin checks.
- :mod:`.frames`: what the pages draw, as JSON-ready dicts.
- :mod:`.teach`: the taught way-point list of the teach-in panel.
- :mod:`.levels`: assistance levels a controller offers and the gains of each.
- :mod:`.config`: ui_node's parameter schema.
"""
