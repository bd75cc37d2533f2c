"""Operator link over zenoh: telemetry publishing, operator commands, and the monitor's data layer.

Start with :class:`OperatorLink` (runtime side) or :class:`TelemetryClient` (operator tools); the key
layout is in :mod:`bat_deploy.telemetry.keys`, the wire encoding in :mod:`bat_deploy.telemetry.codec`, the
session rules (loopback default, authenticated network configs) in :mod:`bat_deploy.telemetry.config`.
"""
