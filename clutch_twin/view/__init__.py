"""``clutch-twin view``: the operator's screen of a running (or recorded) bench in a browser.

* :mod:`~clutch_twin.view.panels`: which chart a signal goes on (from the topics
  present, for every bench), decimated series buffers and the bench state
  (program, trips, estop, diagnostics); no ROS import.
* :mod:`~clutch_twin.view.live`: the DDS subscriber node (rclpy) feeding them.
* :mod:`~clutch_twin.view.bagsource`: the same page fed from a recorded bag.
* :mod:`~clutch_twin.view.server`: the HTTP server (standard library,
  Server-Sent Events), command authorisation and the CLI verb.
* :mod:`~clutch_twin.view.foxglove_live`: optional Foxglove WebSocket server.
* ``static/``: the page (HTML, JS, CSS), shipped as package data, no CDN.
"""
