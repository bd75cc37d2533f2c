"""Operator link over zenoh: telemetry publishing, operator commands, and the monitor's data layer.

Start with :class:`OperatorLink` (runtime side) or :class:`TelemetryClient` (operator tools); the key
layout is in :mod:`bat_deploy.io.telemetry.keys`, the wire encoding in :mod:`bat_deploy.io.telemetry.codec`, the
session rules (loopback default, authenticated network configs) in :mod:`bat_deploy.io.telemetry.config`.
"""
