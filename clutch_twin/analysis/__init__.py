"""Offline analyses of bags (DESIGN §2): no rclpy below here.

Each analysis is one module of this package that defines ``NAME`` (the
``clutch-twin analyze NAME`` verb), ``HELP`` (one line), ``add_arguments(parser)``
and ``run(args) -> int``; :mod:`clutch_twin.analysis.cli` finds them.
"""
