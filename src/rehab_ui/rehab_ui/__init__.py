"""rehab_ui: the patient's display and the therapist's console of one station.

``ui_node`` (:mod:`rehab_ui.nodes.ui_node`) subscribes to a station's topics (relative names,
so a namespace selects the station), serves ``/patient`` and ``/console`` over HTTP and a
WebSocket from its own process, and turns console actions into the station's services.
The ROS-free parts (decimation, command validation, rate limiting, access rules, the
frames the pages draw) live in :mod:`rehab_ui.core`.
"""
